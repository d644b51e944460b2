# The paper's static+object ablation (Tab. 4: PON's 14 classes) at the paper's size on real nuScenes
# (configs/paper_static_object.yaml), for GPUs. "Post" averages the single-frame network's BEV outputs over
# the frames instead of aggregating in the network.
#   bevlab ablate --grid configs/ablations/objects.yaml --out runs/objects --parallel 4 --seeds 0 1 2 \
#       --overlay my_nuscenes.yaml
title: "Static+object ablation (paper Tab. 4), nuScenes"
base: [../paper_static_object.yaml, setting/static_object.yaml]
seeds: [0]
rows:
  - {name: BEV, overlays: [components/bev.yaml]}
  - {name: BEV+Temp, overlays: [components/bev_temp.yaml]}
  - {name: BEV+Img, overlays: [components/img_bev.yaml]}
  - {name: BEV+Img+Post, overlays: [components/post_mean.yaml]}
  - {name: BEV+Img+Temp, overlays: [components/img_bev_temp.yaml]}
table: {columns: [BEV, Image, Temp, Post]}
orderings:  # the orderings the paper claims (Tab. 4), each with a verdict over the seeds
  metric: 14-Mean
  claims:
    - {claim: the image branch is crucial for objects, better: BEV+Img, worse: BEV}
    - {claim: the image branch is crucial for objects (car), better: BEV+Img, worse: BEV, metric: iou/car}
    - {claim: temporal aggregation helps, better: BEV+Temp, worse: BEV}
    - {claim: in-network aggregation beats post-processing, better: BEV+Img+Temp, worse: BEV+Img+Post}
    - claim: the full method is best
      better: BEV+Img+Temp
      worse: [BEV, BEV+Temp, BEV+Img, BEV+Img+Post]
