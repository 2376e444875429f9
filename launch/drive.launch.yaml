# The drive of drive.launch.py in YAML: the same nodes, arguments and end.
#   ros2 launch imdrive_sensorless drive.launch.yaml [scenario:=...] [estimator:=...]
#   [feedback:=...] [namespace:=/drive1] [record:=true bag:=DIR] [publish_clock:=true|false]
#   [log_level:=info]
launch:
  - arg: {name: scenario, default: paper-step-detuned, description: "scenario name (config/scenarios) or .yaml path"}
  - arg: {name: estimator, default: rdkf+rs, description: "estimator kind (rdkf | dkf | ekf | mras | rfo) or shipped preset (config/presets/)"}
  - arg: {name: feedback, default: sensorless, description: "what closes the loop: sensorless | sensored"}
  - arg: {name: namespace, default: "", description: "namespace of the nodes and their topics (e.g. /drive1)"}
  - arg: {name: record, default: "false", description: "record the run with imdrive-record: true | false"}
  - arg: {name: bag, default: drive_bag, description: "the bag directory when record:=true"}
  - arg: {name: publish_clock, default: "true", description: "the plant publishes /clock: false on all drives of a graph but one"}
  - arg: {name: log_level, default: info, description: "the nodes' log level"}
  - group:
      children:
        - push-ros-namespace: {namespace: "$(var namespace)"}
        - node:
            pkg: imdrive_sensorless
            exec: estimator_node
            name: estimator
            output: screen
            ros_args: "--log-level $(var log_level)"
            param:
              - {from: "$(find-pkg-share imdrive_sensorless)/config/estimator.yaml"}
              - {name: scenario, value: "$(var scenario)"}
              - {name: kind, value: "$(var estimator)"}
        - node:
            pkg: imdrive_sensorless
            exec: controller_node
            name: controller
            output: screen
            ros_args: "--log-level $(var log_level)"
            param:
              - {from: "$(find-pkg-share imdrive_sensorless)/config/controller.yaml"}
              - {name: scenario, value: "$(var scenario)"}
              - {name: feedback, value: "$(var feedback)"}
        - node:
            pkg: imdrive_sensorless
            exec: imdrive-record
            args: "--out $(var bag) --quiet"
            output: screen
            if: "$(var record)"
            ros_args: "--log-level $(var log_level)"
        # the plant starts the loop once its subscribers are there; its end ends the launch
        - node:
            pkg: imdrive_sensorless
            exec: plant_node
            name: plant
            output: screen
            on_exit: shutdown
            unless: "$(var record)"
            ros_args: "--log-level $(var log_level)"
            param:
              - {from: "$(find-pkg-share imdrive_sensorless)/config/plant.yaml"}
              - {name: scenario, value: "$(var scenario)"}
              - {name: exit_when_done, value: true}
              - {name: publish_clock, value: "$(var publish_clock)"}
              - {name: wait_for_subscribers, value: 2}
        - node:
            pkg: imdrive_sensorless
            exec: plant_node
            name: plant
            output: screen
            on_exit: shutdown
            if: "$(var record)"
            ros_args: "--log-level $(var log_level)"
            param:
              - {from: "$(find-pkg-share imdrive_sensorless)/config/plant.yaml"}
              - {name: scenario, value: "$(var scenario)"}
              - {name: exit_when_done, value: true}
              - {name: publish_clock, value: "$(var publish_clock)"}
              - {name: wait_for_subscribers, value: 3}
