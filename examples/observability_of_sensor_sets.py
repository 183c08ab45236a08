"""Which on-board sensor sets make the contact-point acceleration observable?

For every preset vehicle, the augmented system of Eqs. (31)-(32) (vehicle
states plus the random-walk contact accelerations) is checked for four sensor
sets at the paper's 1 ms sampling: body acceleration only, all DOF
accelerations, suspension elongations only, accelerations + elongations.
"""

from vbitools.modelling.contact_point import observability_survey
from vbitools.physics.vehicles import vehicle_from_preset


def main() -> None:
    print(f"{'vehicle':<12} {'sensor set':<36} {'rank':>9} {'PBH(1)':>7} {'cond':>10}  verdict")
    for preset in ("sprung-mass", "quarter-car", "two-axle", "three-axle"):
        reports = observability_survey(vehicle_from_preset(preset), 1e-3)
        for label, report in reports.items():
            print(f"{preset:<12} {label:<36} {report.rank:>4}/{report.n_states:<4} {report.pbh_rank_at_1:>7} "
                  f"{report.condition_number:>10.2e}  {'observable' if report.observable else 'NOT observable'}")


if __name__ == "__main__":
    main()
