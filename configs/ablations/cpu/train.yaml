# CPU-sized training of the ablation grids (*_cpu.yaml): 4 epochs of 125 batches of 4 clips (500 steps, about
# 1.3 passes over the 1520 training clips of 38 scenes), validation on the first 20 batches (80 clips) after each epoch to
# pick the best checkpoint; the grid then tests it on the whole validation split. lr 1e-3 (the paper: 1e-4 over
# 30 epochs on a GPU) as in the quickstart.
trainer:
  max_epochs: 4
  limit_train_batches: 125
  limit_val_batches: 20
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
