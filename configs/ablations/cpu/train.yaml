# CPU-sized training of the ablation grids (*_cpu.yaml), sized so that the 21 runs of static_cpu.yaml (3 seeds),
# their tests and sweeps fit in about an hour on 2 CPU cores (measured: 67 min, partly on a shared machine):
# 2 epochs of 100 batches of 4 clips (200 steps, 800 of the 1520 training clips of 38 scenes), validation on the
# first 10 batches (40 clips) after each epoch to pick the best checkpoint; the grid then tests it on the whole
# validation split. lr 1e-3 (the paper: 1e-4 over 30 epochs on a GPU), as in the quickstart.
trainer:
  max_epochs: 2
  limit_train_batches: 100
  limit_val_batches: 10
  num_sanity_val_steps: 0
  log_every_n_steps: 25
model:
  init_args:
    val_images: 2
    optimizer:
      class_path: torch.optim.Adam
      init_args:
        lr: 1.0e-3
        weight_decay: 1.0e-4
