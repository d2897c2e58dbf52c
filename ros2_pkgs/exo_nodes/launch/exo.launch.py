"""Launch file for a full ROS 2 Jazzy install: the same graph as `exo run`, as launch_ros Nodes.

    ros2 launch exo_nodes exo.launch.py recording:=run.mcap out:=out.mcap [fast:=true]
        [rate:=2.0] [check:=full|stamps|none] [topics:=/a,/b] [pipeline:=chair]

The node list, parameters and flow-control wiring come from exo_nodes.launcher (default_graph:
player -> recorder; chair_pipeline with pipeline:=chair, the graph `exo demo` runs),
so this file and `exo run` cannot drift apart. When the recorder exits (it has drained and
written OUT.summary.json) the launch shuts down.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from exo_nodes.launcher import default_graph, executable_of, ros_parameters
from exo_nodes.pipelines import chair_pipeline

ARGUMENTS = {
    "recording": ("", "MCAP recording to replay"),
    "out": ("out.mcap", "output MCAP (OUT.summary.json beside it)"),
    "rate": ("1.0", "replay speed, x real time"),
    "fast": ("false", "as fast as the graph takes it"),
    "check": ("full", "input checks in the player: full, stamps or none"),
    "topics": ("", "comma-separated topics to record (default: see exo run --help)"),
    "pipeline": ("none", "none (player -> recorder) or chair (fitter and interface estimator between)"),
}


def _nodes(context):
    arg = {name: LaunchConfiguration(name).perform(context) for name in ARGUMENTS}
    fast = arg["fast"].lower() in ("1", "true", "yes")
    if arg["pipeline"] == "chair":
        specs = chair_pipeline(arg["recording"], arg["out"], rate=float(arg["rate"]), fast=fast, check=arg["check"])
    else:
        specs = default_graph(arg["recording"], arg["out"], topics=[t for t in arg["topics"].split(",") if t],
                              rate=float(arg["rate"]), fast=fast, check=arg["check"])
    nodes = [Node(package="exo_nodes", executable=executable_of(spec), name=spec.name,
                  parameters=[ros_parameters(spec)], output="screen") for spec in specs]
    recorder = next(n for n, spec in zip(nodes, specs) if spec.name == "recorder")
    on_done = RegisterEventHandler(OnProcessExit(target_action=recorder,
                                                 on_exit=[EmitEvent(event=Shutdown(reason="recorder done"))]))
    return [*nodes, on_done]


def generate_launch_description() -> LaunchDescription:
    declared = [DeclareLaunchArgument(name, default_value=default, description=text)
                for name, (default, text) in ARGUMENTS.items()]
    return LaunchDescription([*declared, OpaqueFunction(function=_nodes)])
