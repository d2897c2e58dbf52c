"""Launch file for a full ROS 2 Jazzy install: the same graph as `exo run`, as launch_ros Nodes.

    ros2 launch exo_nodes exo.launch.py recording:=run.mcap out:=out.mcap [fast:=true]
        [rate:=2.0] [check:=full|stamps|none] [topics:=/a,/b] [graph:=auto|chair|lift|none]

The node list, parameters and flow-control wiring come from exo_nodes.pipelines.graph_for,
the choice `exo run` makes (graph:=auto reads the recording's /recording/info scenario), so
this file and `exo run` cannot drift apart. The graph runs on the launch's ROS_DOMAIN_ID (a
launch is for other ROS tools to see); a second graph on that domain stops with one line. When the recorder exits (it has drained and
written OUT.summary.json) the launch shuts down.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from exo_nodes.launcher import executable_of, ros_parameters
from exo_nodes.pipelines import GRAPHS, graph_for

ARGUMENTS = {
    "recording": ("", "MCAP recording to replay"),
    "out": ("out.mcap", "output MCAP (OUT.summary.json beside it)"),
    "rate": ("1.0", "replay speed, x real time"),
    "fast": ("false", "as fast as the graph takes it"),
    "check": ("full", "input checks in the player: full, stamps or none"),
    "topics": ("", "comma-separated topics to record (default: see exo run --help)"),
    "graph": ("auto", f"{' | '.join(GRAPHS)}: auto from /recording/info scenario, none = player -> recorder"),
}


def _nodes(context):
    arg = {name: LaunchConfiguration(name).perform(context) for name in ARGUMENTS}
    fast = arg["fast"].lower() in ("1", "true", "yes")
    choice = graph_for(arg["recording"], arg["out"], arg["graph"], rate=float(arg["rate"]), fast=fast,
                       check=arg["check"], topics=[t for t in arg["topics"].split(",") if t])
    if choice.note:
        print(f"note: {choice.note}")
    specs = choice.specs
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
