name: kalmannet
architecture: authors     # authors: the GRU on its input, [GRU branch, trunk branch] of head_width each, a Linear to
                          # the gain (common/networks.py) | projected: a projection before the GRU, one Linear on
                          # [GRU output, trunk output] (ours before issue 53)
head_width: 128           # authors: each branch's width (their out_dim)
init_diag: 0.5      # initial diag(K) (appendix A; the authors' bias 0.5 I)
init_weight_std: 1.0e-3   # the gain layer's weights at this scale (the authors' 1e-3)
dropout: 0.9        # on [GRU branch, trunk branch] before the gain layer, in training (the authors' p = 0.9)
