name: kalmannet
init_diag: 0.5      # initial diag(K) (appendix A; the authors' bias 0.5 I)
init_weight_std: 1.0e-3   # the gain layer's weights at this scale (the authors' 1e-3)
dropout: 0.9        # on [GRU branch, trunk branch] before the gain layer, in training (the authors' p = 0.9)
