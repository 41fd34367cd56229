"""The export stage: takes a SampledPlan and gives plan.mcap (ROS 2 / PX4 setpoints, the mission
and vehicle attached); reads a plan.mcap back into a PlanRecording (for verify and inspect).

File format (contract, project issue 4):

- MCAP, profile `ros2`; schemas `ros2msg` named `pkg/msg/Type`: the upstream .msg texts of ROS 2
  Jazzy and of px4_msgs of the chosen PX4 release (shipped in `msg/`, see msg/SOURCES.txt),
  concatenated as rosbag2 does (ros.py); messages `cdr` serialized by rosbags' typestore.
- Chunked, chunk size 768 KiB, no compression; chunk, data-section, summary and attachment
  CRCs; Statistics, chunk/message/attachment/metadata indexes and summary offsets.
- Each channel has `offered_qos_profiles` in the YAML rosbag2 (Humble) records: reliable,
  volatile; transient-local for the one-shot `/robot_description` and `/amplan/markers`. A
  `rosbag2` metadata record as rosbag2's MCAP plugin writes it on Jazzy (rosbag2.py).
- Framing (framing.py): a lead-in (hover at the start pose) before and a tail (hold at the final
  pose) after the plan's own samples, the heartbeat throughout.
- Times: log_time = publish_time = header stamp = start_time_ns + lead-in + round(t·1e9) ns, t
  mission time (< 0 in the lead-in); PX4 `timestamp` = 0 (PX4 stamps on arrival) unless
  px4_timestamp is 'stamp' (that time in µs). Every sample of the file gives one message on each
  per-sample topic; the one-shot topics are written once with the first message.
- Metadata record `amplan` (versions, mission/vehicle names, files, sha256, frame conventions,
  rate, planner, start time, mission start, lead-in and tail, PX4 release and timestamps,
  segment table as JSON, mission time); attachments `mission.yaml` and
  `vehicle.yaml` (application/yaml).
- Plans without feedforward (kinematic baseline, `has_feedforward == False`) have no
  `/amplan/feedforward` and `/amplan/rotor_thrust` channels and an empty JointState.effort.
- Deterministic: the same plan gives a byte-identical file (no wall-clock time anywhere).

Topics (ros.TOPICS): /fmu/in/trajectory_setpoint (NED), /fmu/in/offboard_control_mode,
/amplan/base_pose, /amplan/base_twist, /amplan/base_accel (world), /amplan/joint_setpoint,
/amplan/feedforward (base_link), /amplan/rotor_thrust, /amplan/tool_pose, /amplan/segment (JSON),
/tf (world → base_link → links → tool), /robot_description (URDF), /amplan/markers.
"""
from .reader import (InconsistentPlanError, McapInfo, PlanRecording, SegmentRow, TopicStats,
                     mcap_info, read_mcap)
from .ros import TOPICS, TopicSpec
from .writer import write_mcap

__all__ = ["write_mcap", "read_mcap", "mcap_info", "InconsistentPlanError", "PlanRecording", "McapInfo", "SegmentRow",
           "TopicStats", "TOPICS", "TopicSpec"]
