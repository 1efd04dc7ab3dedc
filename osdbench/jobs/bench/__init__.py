"""``osdbench bench``: timings to ``reports/bench.csv`` (median and p95 over repeats after warm-up).

Rows (``name``, ``size``, ``batch``, ``torch_threads``):

* ``online_latency/<row>``: ms per frame of ``OnlineTracker.step`` at batch 1 (the full loop: priors,
  network, filter, dynamics) for OSDCap (``kalmannet``), cKF (``classical_kf``), PD only (``none``) and
  QuaMo (``quamo``: ``dynamics=quamo``, no physics) at default and paper sizes, on one thread (the
  target: <= 5 ms on one core) and on every core; ``online_latency_compiled/...`` with ``compile=true``
  (``--compile``; ``setup_s`` is the compile time);
* ``online_step_part/<part>`` (``--parts parts``): one KalmanNet step split into network, priors, fk,
  dynamics and the rest, and ``non_network`` = the step minus the network (mean over repeats, batch 1,
  1 thread);
* ``network_precision/<format>`` (``--parts precision``): the paper-size network's linear layers (folded
  as the inference step reads them) one after another at batch 1, 1 thread, weights in float32 / float16 /
  bfloat16 / int8 (weight-only, per-row scales), floor = those bytes at the measured bandwidth;
  ``precision_mpjpe/<format>`` (with ``--precision-run RUN_DIR``): that trained run's test MPJPE with its
  linear weights rounded to each format (``delta_mm`` against float32);
* ``ukf_step/filterpy`` (``--parts ukf``): one predict + update of filterpy's UnscentedKalmanFilter on the
  67-dim state with identity models, one sequence (the cost a UKF gain source would add per frame);
* ``priors_M_h/threads<n>``: M(q) and h(q, qd) from Pinocchio in our coordinates, per sample vs batch
  size (1, 8, 64, 256);
* ``train_throughput/osdcap``: frames per second, forward + backward + optimizer step, batch 64
  (``train_throughput_compiled`` with ``--compile``); ``train_throughput/osdcap_pd_mass_scaled`` the same with
  ``dynamics=pd_mass_scaled`` (the support at the centre of mass, the PD force M(q) a);
  ``train_throughput/osdcap_pd_mass_scaled_relative_damping`` with ``dynamics.control.damping=relative`` too (the
  PD damped toward its target's velocity);
  ``train_throughput/osdcap_pd_mass_scaled_restart_50pct_missing`` with ``model.after_gap=restart`` too, on a batch
  with half its frames missing in bursts (the loop restarts where a gap ends);
* ``eval_throughput/<filter>``: frames per second of the non-learned rows;
* ``refine_throughput/default/passes=1|2``: frames per second of the shipped model's loop over a 1,000-frame
  recording as ``osdbench refine`` runs it, forward only and forward and backward (the IK not included);
* ``refine_end_to_end/103_frames``, ``refine_end_to_end/1500_frames_view`` (``--parts refine_e2e``): the wall
  time of ``osdbench refine`` as a command (start-up, IK, both passes, files; the second with ``--view``) on
  Human3.6M joints from a shipped CMU walk (``osdbench/jobs/bench/refine_e2e.py``);
* ``sweep_wall/ckf_ratios`` (``--sweep``): wall time of ``osdbench sweep ablation=ckf_ratios
  profile=default`` in a scratch directory;
* ``sweep_throughput/n_workers=1|auto`` (``--parts throughput``): trials per hour of the same sweep with
  short trainings (4 batches per epoch, one seed: 8 trials, 6 of them trained), one worker against one
  per core -- the scale-out figure, start-up costs included.

The analytical floor beside each network figure: ``flops_per_frame`` and ``weight_bytes_per_frame``
of its linear layers, the machine's limits measured here on the same thread count (``peak_gflops``:
a large float32 GEMM; ``bandwidth_gbs``: repeated reads of a buffer the size of the weights), the floor
``floor_us = max(flops / peak, bytes / bandwidth)`` per frame and ``ratio = measured / floor``. For the
priors the floor is Pinocchio's own ``crba`` + ``rnea`` per sample (so the ratio is our conversion
overhead). ``--parts online,priors`` reruns only those parts and keeps the CSV's other rows. With a
previous CSV (``--baseline``, default ``reports/bench_baseline.csv`` when present)
``reports/bench.md`` puts the two side by side. Targets are never asserted in tests: ``--quick`` only
has to produce the CSV.
"""

from osdbench.jobs.bench.main import main

__all__ = ["main"]
