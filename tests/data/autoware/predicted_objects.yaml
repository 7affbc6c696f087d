# autoware_perception_msgs/msg/PredictedObjects: written from the autoware_msgs message definitions by tests/test_io_autoware.py
# (predicted_objects_sample), in the layout `ros2 topic echo` prints.
header:
  stamp:
    sec: 1765533600
    nanosec: 100000000
  frame_id: map
objects:
- object_id:
    uuid:
    - 1
    - 1
    - 1
    - 1
    - 1
    - 1
    - 1
    - 1
    - 1
    - 1
    - 1
    - 1
    - 1
    - 1
    - 1
    - 1
  existence_probability: 1.0
  classification:
  - label: 1
    probability: 0.9
  - label: 0
    probability: 0.1
  kinematics:
    initial_pose_with_covariance:
      pose:
        position:
          x: 30.0
          y: 3.5
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 1.0
          w: 6.123233995736766e-17
      covariance:
      - 0.18
      - 0.02
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.02
      - 0.08
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.01
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.01
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.01
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.05
    initial_twist_with_covariance:
      twist: &id001
        linear:
          x: 0.0
          y: 0.0
          z: 0.0
        angular:
          x: 0.0
          y: 0.0
          z: 0.0
      covariance:
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
    initial_acceleration_with_covariance:
      accel: *id001
      covariance:
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
    predicted_paths:
    - path:
      - position:
          x: 30.0
          y: 3.5
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 1.0
          w: 6.123233995736766e-17
      - position:
          x: 26.0
          y: 3.5
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 1.0
          w: 6.123233995736766e-17
      - position:
          x: 22.0
          y: 3.5
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 1.0
          w: 6.123233995736766e-17
      - position:
          x: 18.0
          y: 3.5
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 1.0
          w: 6.123233995736766e-17
      - position:
          x: 14.0
          y: 3.5
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 1.0
          w: 6.123233995736766e-17
      - position:
          x: 10.0
          y: 3.5
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 1.0
          w: 6.123233995736766e-17
      - position:
          x: 6.0
          y: 3.5
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 1.0
          w: 6.123233995736766e-17
      - position:
          x: 2.0
          y: 3.5
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 1.0
          w: 6.123233995736766e-17
      - position:
          x: -2.0
          y: 3.5
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 1.0
          w: 6.123233995736766e-17
      - position:
          x: -6.0
          y: 3.5
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 1.0
          w: 6.123233995736766e-17
      - position:
          x: -10.0
          y: 3.5
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 1.0
          w: 6.123233995736766e-17
      - position:
          x: -14.0
          y: 3.5
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 1.0
          w: 6.123233995736766e-17
      - position:
          x: -18.0
          y: 3.5
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 1.0
          w: 6.123233995736766e-17
      time_step:
        sec: 0
        nanosec: 500000000
      confidence: 0.8
    - path:
      - position:
          x: 30.0
          y: 3.5
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 1.0
          w: 6.123233995736766e-17
      - position:
          x: 27.0
          y: 3.4625
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 0.9998000066665778
          w: -0.019998666693333035
      - position:
          x: 24.0
          y: 3.35
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 0.9992001066609779
          w: -0.03998933418663413
      - position:
          x: 21.0
          y: 3.1625
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 0.9982005399352042
          w: -0.05996400647944459
      - position:
          x: 18.0
          y: 2.9
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 0.9968017063026194
          w: -0.0799146939691727
      - position:
          x: 15.0
          y: 2.5625
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 0.9950041652780257
          w: -0.09983341664682818
      - position:
          x: 12.0
          y: 2.1500000000000004
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 0.9928086358538663
          w: -0.1197122072889194
      - position:
          x: 9.0
          y: 1.6624999999999999
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 0.9902159962126371
          w: -0.13954311464423655
      - position:
          x: 6.0
          y: 1.1
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 0.9872272833756269
          w: -0.1593182066142458
      - position:
          x: 3.0
          y: 0.46250000000000036
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 0.9838436927881214
          w: -0.17902957342582407
      - position:
          x: 0.0
          y: -0.25
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 0.9800665778412416
          w: -0.1986693307950611
      - position:
          x: -3.0
          y: -1.0374999999999996
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 0.9758974493306055
          w: -0.21822962308086924
      - position:
          x: -6.0
          y: -1.8999999999999995
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 0.9713379748520297
          w: -0.23770262642713452
      time_step:
        sec: 0
        nanosec: 500000000
      confidence: 0.4
  shape:
    type: 0
    footprint:
      points: []
    dimensions:
      x: 4.6
      y: 1.9
      z: 1.5
- object_id:
    uuid:
    - 2
    - 2
    - 2
    - 2
    - 2
    - 2
    - 2
    - 2
    - 2
    - 2
    - 2
    - 2
    - 2
    - 2
    - 2
    - 2
  existence_probability: 1.0
  classification:
  - label: 7
    probability: 0.9
  - label: 0
    probability: 0.1
  kinematics:
    initial_pose_with_covariance:
      pose:
        position:
          x: 14.0
          y: -5.0
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 0.7071067811865475
          w: 0.7071067811865476
      covariance:
      - 0.18
      - 0.02
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.02
      - 0.08
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.01
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.01
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.01
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.05
    initial_twist_with_covariance:
      twist: &id002
        linear:
          x: 0.0
          y: 0.0
          z: 0.0
        angular:
          x: 0.0
          y: 0.0
          z: 0.0
      covariance:
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
    initial_acceleration_with_covariance:
      accel: *id002
      covariance:
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
    predicted_paths:
    - path:
      - position:
          x: 14.0
          y: -5.0
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 0.7071067811865475
          w: 0.7071067811865476
      - position:
          x: 14.0
          y: -4.35
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 0.7071067811865475
          w: 0.7071067811865476
      - position:
          x: 14.0
          y: -3.7
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 0.7071067811865475
          w: 0.7071067811865476
      - position:
          x: 14.0
          y: -3.05
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 0.7071067811865475
          w: 0.7071067811865476
      - position:
          x: 14.0
          y: -2.4
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 0.7071067811865475
          w: 0.7071067811865476
      - position:
          x: 14.0
          y: -1.75
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 0.7071067811865475
          w: 0.7071067811865476
      - position:
          x: 14.0
          y: -1.0999999999999996
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 0.7071067811865475
          w: 0.7071067811865476
      - position:
          x: 14.0
          y: -0.4500000000000002
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 0.7071067811865475
          w: 0.7071067811865476
      - position:
          x: 14.0
          y: 0.20000000000000018
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 0.7071067811865475
          w: 0.7071067811865476
      - position:
          x: 14.0
          y: 0.8500000000000005
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 0.7071067811865475
          w: 0.7071067811865476
      - position:
          x: 14.0
          y: 1.5
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 0.7071067811865475
          w: 0.7071067811865476
      - position:
          x: 14.0
          y: 2.1500000000000004
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 0.7071067811865475
          w: 0.7071067811865476
      - position:
          x: 14.0
          y: 2.8000000000000007
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 0.7071067811865475
          w: 0.7071067811865476
      time_step:
        sec: 0
        nanosec: 500000000
      confidence: 1.0
  shape:
    type: 1
    footprint:
      points: []
    dimensions:
      x: 0.8
      y: 0.8
      z: 1.7
- object_id:
    uuid:
    - 3
    - 3
    - 3
    - 3
    - 3
    - 3
    - 3
    - 3
    - 3
    - 3
    - 3
    - 3
    - 3
    - 3
    - 3
    - 3
  existence_probability: 1.0
  classification:
  - label: 3
    probability: 0.9
  - label: 0
    probability: 0.1
  kinematics:
    initial_pose_with_covariance:
      pose:
        position:
          x: -20.0
          y: 0.0
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 0.0
          w: 1.0
      covariance:
      - 0.18
      - 0.02
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.02
      - 0.08
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.01
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.01
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.01
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.05
    initial_twist_with_covariance:
      twist: &id003
        linear:
          x: 0.0
          y: 0.0
          z: 0.0
        angular:
          x: 0.0
          y: 0.0
          z: 0.0
      covariance:
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
    initial_acceleration_with_covariance:
      accel: *id003
      covariance:
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
      - 0.0
    predicted_paths:
    - path:
      - position:
          x: -20.0
          y: 0.0
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 0.0
          w: 1.0
      - position:
          x: -17.5
          y: 0.0
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 0.0
          w: 1.0
      - position:
          x: -15.0
          y: 0.0
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 0.0
          w: 1.0
      - position:
          x: -12.5
          y: 0.0
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 0.0
          w: 1.0
      - position:
          x: -10.0
          y: 0.0
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 0.0
          w: 1.0
      - position:
          x: -7.5
          y: 0.0
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 0.0
          w: 1.0
      - position:
          x: -5.0
          y: 0.0
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 0.0
          w: 1.0
      - position:
          x: -2.5
          y: 0.0
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 0.0
          w: 1.0
      - position:
          x: 0.0
          y: 0.0
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 0.0
          w: 1.0
      - position:
          x: 2.5
          y: 0.0
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 0.0
          w: 1.0
      - position:
          x: 5.0
          y: 0.0
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 0.0
          w: 1.0
      - position:
          x: 7.5
          y: 0.0
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 0.0
          w: 1.0
      - position:
          x: 10.0
          y: 0.0
          z: 0.0
        orientation:
          x: 0.0
          y: 0.0
          z: 0.0
          w: 1.0
      time_step:
        sec: 0
        nanosec: 500000000
      confidence: 0.6
  shape:
    type: 2
    footprint:
      points:
      - x: 6.0
        y: 1.3
        z: 0.0
      - x: -6.0
        y: 1.3
        z: 0.0
      - x: -6.0
        y: -1.3
        z: 0.0
      - x: 6.0
        y: -1.3
        z: 0.0
      - x: 6.5
        y: 0.0
        z: 0.0
    dimensions:
      x: 13.0
      y: 2.6
      z: 3.2
