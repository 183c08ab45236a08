"""Does a sampled ISO 8608 profile have the PSD of its class?

Samples 2 km of class A-D roads and compares the Welch PSD at a few
wavenumbers with G_d(n) = G_d(n0) (n/n0)^-2 (ISO 8608:2016).
"""

import numpy as np
from scipy.signal import welch

from vbitools.physics.road import iso8608_psd, iso8608_road


def main() -> None:
    dx = 0.05
    x = np.arange(0.0, 2000.0, dx)
    probe = np.array([0.05, 0.1, 0.2, 0.5, 1.0])
    print("n (cycle/m):      ", probe)
    for seed, road_class in enumerate("ABCD"):
        n, psd = welch(iso8608_road(road_class, seed=seed).elevation(x), fs=1.0 / dx, nperseg=8192)
        measured = np.interp(probe, n, psd)
        print(f"class {road_class}: measured/ISO", np.round(measured / iso8608_psd(probe, road_class), 2))


if __name__ == "__main__":
    main()
