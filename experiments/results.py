"""The command line of ``formation.reference.results``: keep what run folders measured, render the README's table.

.venv/bin/python experiments/results.py collect "V-3 (make train)=outputs/v3_make_train" --page training.md
.venv/bin/python experiments/results.py render --readme README.md
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from formation.reference.results import main  # noqa: E402

if __name__ == "__main__":
    main()
