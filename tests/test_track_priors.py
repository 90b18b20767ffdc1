"""analysis/track_priors.py (docs/real_scenes.md): the tracks' samples at
the estimator's velocity prior and their re-initializations.

Oracle: on the case study (one slow obstacle, the paper's 1 m/s prior, 2 cm
noise: nothing is gated) a track is at the prior only in its birth sample,
before its second measurement, and every later measurement is accepted.
"""

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_case_study_track_is_at_the_prior_only_at_birth(capsys):
    spec = importlib.util.spec_from_file_location(
        "track_priors", ROOT / "analysis" / "track_priors.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert module.main([str(ROOT / "diagrams/scenarios/kyriakopoulos1993.yaml")]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[1] == "track samples at_prior reinitialized gated accepted"
    name, samples, at_prior, reinit, gated, accepted = lines[2].split()
    assert (int(at_prior), int(reinit), int(gated)) == (1, 0, 0)
    assert int(accepted) == int(samples) - 1 > 100
    assert lines[-1].endswith(
        "samples at the prior 1 of " + samples + "; re-initializations 0"
    )
