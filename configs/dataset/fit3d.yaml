# Real protocol loader (fit3d ground truth + TRACE outputs). Set root to where you hold the data.
name: fit3d
root: ${oc.env:OSDBENCH_FIT3D_ROOT,data/fit3d}
trace_root: ${.root}/trace
fps: 25.0
window: 100
stride: 100
