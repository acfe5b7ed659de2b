"""Two lockstep stages side by side (namespaces /stage_a and /stage_b) do not cross-talk.

Each stage has its own plant, controller, trajectory and clock (/stage_x/clock). They
run at the same time with different steps; each run must equal its own offline
simulation sample by sample, which any mixed-up message would break.
"""

import subprocess
import sys

import numpy as np
import pytest

from nodes_support import ROOT, load_samples, node_env
from pea_stage.core.gains import THESIS
from pea_stage.core.ntsmc import SampledNtsmc
from pea_stage.core.reference import StepReference
from pea_stage.core.simulate import simulate_sampled

pytestmark = pytest.mark.wall_clock  # never beside another wall-clock test (conftest.py)

DURATION = 0.3


def test_two_namespaced_stages_run_side_by_side_without_cross_talk(tmp_path):
    runs = {}
    for namespace, amplitude in (("stage_a", 10.0), ("stage_b", 4.0)):
        out = tmp_path / namespace
        cmd = [str(ROOT / "scripts" / "run_experiment.sh"), "-p", "thesis", "-o", str(out),
               "-n", namespace, "-t", "120", "-s", f"trajectory:step.duration:={DURATION}",
               "-s", f"trajectory:step.amplitude_um:={amplitude}"]
        env = dict(node_env(), PYTHON=sys.executable)
        runs[namespace] = (amplitude, out, subprocess.Popen(
            cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True))
    for namespace, (amplitude, out, process) in runs.items():
        output, _ = process.communicate(timeout=150)
        assert process.returncode == 0, output
        samples = load_samples(out / "samples.csv")
        offline = simulate_sampled(SampledNtsmc(THESIS, period=1e-4),
                                   StepReference(amplitude, duration=DURATION), period=1e-4)
        assert len(samples["x"]) == len(offline.x), namespace
        assert np.all(samples["xd"] == amplitude), namespace
        assert np.max(np.abs(samples["x"] - offline.x)) < 1e-6, namespace
