# Real CMU motion capture retargeted to the proxy (shipped in the package); an out-of-domain test set.
name: cmu
seed: 0
fps: 25.0
window: 100
stride: 50
align: recording            # the paper's protocol: whole recording aligned at frame 0, then cut into windows;
                             # window: each window aligned at its own first frame (hides drift)
test_clips: all              # all: every clip tests (out of domain) | a list of clip names (e.g. [07_01, 01_01]):
                             # those test, the others train (`osdbench data show dataset=cmu` lists them)
train_draws: 1               # independent observation draws per training clip (each its own sequence)
