# Real protocol loader (sportspose ground truth + TRACE outputs). Set root to where you hold the data.
name: sportspose
root: ${oc.env:OSDBENCH_SPORTSPOSE_ROOT,data/sportspose}
trace_root: ${.root}/trace
fps: 25.0
window: 100
stride: 100
