# CPU-sized training of the ablation grids (*_cpu.yaml): 2 epochs of 100 batches of 4 clips (200 steps, 800 of
# the 1520 training clips of 38 scenes); after each epoch validation on the whole val split (5 scenes) picks the
# best checkpoint, and the grid tests it on the scene-disjoint test split (5 other scenes): no clip that is
# reported takes part in the selection (docs/ablation.md, "Selection and test"). lr 1e-3, as in the quickstart.
trainer:
  max_epochs: 2
  limit_train_batches: 100
  num_sanity_val_steps: 0
  log_every_n_steps: 25
model:
  init_args:
    optimizer:
      class_path: torch.optim.Adam
      init_args:
        lr: 1.0e-3
        weight_decay: 1.0e-4
