# Prediction files for a trained run: one picture per sample (camera image with the prediction projected onto the
# ground, truth, prediction, TP/FN/FP per class), optional probabilities and one video per scene, written by
# bevlab.tasks.BEVPredictionWriter for the data module's evaluation split.
#   bevlab predict --config runs/quickstart/version_0/config.yaml --config configs/predict.yaml \
#                  --ckpt_path runs/quickstart/version_0/checkpoints/last.ckpt
# (bevlab viz --ckpt_path ... does the same from the checkpoint alone, and streams with --stream.)
trainer:
  logger: false
  callbacks:
    - class_path: bevlab.tasks.BEVPredictionWriter
      init_args:
        output_dir: predictions
        pictures: true
        probabilities: false
        video: gif          # none | mp4 | gif
        fps: 2.0
        video_scale: 0.5
