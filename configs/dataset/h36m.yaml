# Real protocol loader (h36m ground truth + TRACE outputs). Set root to where you hold the data.
name: h36m
root: ${oc.env:OSDBENCH_H36M_ROOT,data/h36m}
trace_root: ${.root}/trace
fps: 25.0
window: 100
stride: 100
