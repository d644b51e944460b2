# The paper's main ablation (Tab. 3: static classes + occlusion) at the paper's size on real nuScenes: DeepLabV3+
# backbone, 448 x 800 images, N = 4 training / N = 5 evaluation frames (configs/paper_static.yaml), for GPUs; and
# the paper's Fig. "ablation" (frames, gap, pose noise) as evaluation-time sweeps of the full method's runs.
#   bevlab ablate --grid configs/ablations/static.yaml --out runs/static --parallel 4 --seeds 0 1 2 \
#       --overlay my_nuscenes.yaml        # data: {init_args: {dataroot: /data/nuscenes}}
title: "Main ablation (paper Tab. 3), static classes, nuScenes"
base: [../paper_static.yaml, setting/static.yaml]
seeds: [0]
rows:
  - {name: Img, overlays: [components/img.yaml]}
  - {name: Img (BEV-supervised), overlays: [components/img_bev_supervised.yaml]}
  - {name: BEV, overlays: [components/bev.yaml]}
  - {name: Img+Temp, overlays: [components/img_temp.yaml]}
  - {name: Img+BEV, overlays: [components/img_bev.yaml]}
  - {name: BEV+Temp, overlays: [components/bev_temp.yaml]}
  - {name: Img+BEV+Temp, overlays: [components/img_bev_temp.yaml]}
  - name: Img+BEV+Temp (ResNet-50)
    overlays:
      - components/img_bev_temp_resnet.yaml
      - {model: {init_args: {backbone: {init_args: {weights: ResNet50_Weights.IMAGENET1K_V2}}}}}
sweeps: {file: sweeps/temporal.yaml, rows: [Img+BEV+Temp]}
table: {columns: [Image, BEV, Temp, BEV loss, Backbone]}
orderings:  # the orderings the paper claims (Tab. 3, Fig. ablation), each with a verdict over the seeds
  metric: 7-Mean
  claims:
    - {claim: BEV processing matters most, better: BEV, worse: Img}
    - {claim: BEV processing on top of the image branch, better: Img+BEV, worse: Img}
    - {claim: temporal aggregation helps (BEV), better: BEV+Temp, worse: BEV}
    - {claim: temporal aggregation helps (Img), better: Img+Temp, worse: Img}
    - {claim: temporal aggregation helps (Img+BEV), better: Img+BEV+Temp, worse: Img+BEV}
    - claim: the full method is best
      better: Img+BEV+Temp
      worse: [Img, Img+Temp, BEV, Img+BEV, BEV+Temp]
    - {claim: more frames help, better: "Img+BEV+Temp @ frames=5", worse: "Img+BEV+Temp @ frames=1"}
