"""Write the tables of these pages that are generated from the code (the estimators and their settings).

Run ``python docs/_generate.py`` after changing an estimator's registration;
``python docs/_generate.py --check`` lists the pages that differ from the
code without writing (exit status 1). The code read is that of this
checkout (the folder above ``docs``), whatever ``vbitools`` is installed.
"""

import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
sys.path.insert(0, str(DOCS.parent))

from vbitools.pipeline._doctables import main  # noqa: E402  (after the checkout is put first on the path)

if __name__ == "__main__":
    raise SystemExit(main(docs=DOCS))
