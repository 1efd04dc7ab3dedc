max_epochs: 15
batch_size: 64
lr: 5.0e-4
optimizer: adamax
weight_decay: null        # null: the optimizer's own default (adamax 0; QuaMo's AdamW 0.02: trainer=quamo)
warmup_epochs: 5
warmup_lr: null           # null: lr ramps linearly over the warm-up epochs (OSDCap's) | a constant lr for them (QuaMo's)
milestones: [10, 13]
gamma: 0.1
grad_clip: 0.8
num_workers: 0
limit_train_batches: 1.0
validate: false           # run validation each epoch (on the evaluation split; set by `osdbench tune`)
precision: 32
deterministic: true
log_every_n_steps: 10
loss:
  form: authors         # authors: main.py's L1 sums (weights below) | paper: eq. 11-13 with omega1..omega8 |
                        # quamo: QuaMo's (osdbench/core/losses.py, quamo_loss; trainer=quamo)
  authors_weights: [0.5, 5.0, 0.5, 5.0, 0.5, 1.0]   # keypoints, translation (filtered); the same (predicted);
                                                    # contacts; velocity (after the warm-up epochs)
  authors_scale: 1.6
  tracking_t_term: state # rows without a Kalman filter (PD only): state: L_t is the L1 of the whole state q, as the
                         # authors' PD-only branch | root: the root translation only (ours before; CHANGELOG.md)
  sequence_weight: none  # form=authors. none: every sequence as the authors weigh it | observation: each sequence's loss over the
                         # loss its own observation scores (mean-1 weights: near-clean input weighs as much as noisy)
  sequence_weight_floor: 0.05  # sequence_weight=observation: an observation error below this share of the batch's
                               # mean counts as that share (no infinite weight on a perfect input)
  quamo_weights: [0.1, 1.0, 0.1, 1.0]  # form=quamo: translation, pose, their second differences (QuaMo's)
  w_p_filtered: 0.5     # omega1
  w_q_filtered: 0.1     # omega2
  w_p_predicted: 0.7    # omega3
  w_q_predicted: 0.2    # omega4
  w_contact: 0.4        # omega5
  w_acc: 0.14           # omega6
  w_vel: 0.03           # omega7
  w_friction: 0.28      # omega8
  acc_per_frame: true   # acceleration term in units per frame^2 (see osdbench/core/losses.py)
