"""The compiled kernels: each law and the realistic stage defined once, as a step function
on a parameter column and a state column that also runs as plain Python
(:func:`~pea_stage.core.jit.kernel`), and the one voltage rule.

* :mod:`.robust`, :mod:`.pid`, :mod:`.irc`, :mod:`.sign`: the laws (robust_ntsmc, pid_ff,
  irc_pi, sign_smc); :mod:`.law` dispatches on their kind and holds one run of one;
* :mod:`.stage`: the realistic stage (and the published model's exact ZOH form);
* :mod:`.safety`: slew, then range: every voltage passes it once;
* :mod:`.step`: one closed-loop sample, stage → law → record → stage, that the batch loop
  and the fast loop share;
* :mod:`.layout`: the columns' shape.

The batch loop (:mod:`pea_stage.core.batch`) and the fast loop
(:mod:`pea_stage.backends.fastloop`) sit above this package; nothing here imports them.
"""
