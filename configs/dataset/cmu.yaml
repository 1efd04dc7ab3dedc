# Real CMU motion capture retargeted to the proxy (shipped in the package); an out-of-domain test set.
name: cmu
seed: 0
fps: 25.0
window: 100
stride: 50
align: recording            # the paper's protocol: whole recording aligned at frame 0, then cut into windows;
                             # window: each window aligned at its own first frame (hides drift)
