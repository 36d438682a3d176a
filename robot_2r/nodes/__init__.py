"""The suite's rclpy nodes, one per module (docs/design.md)."""
from robot_2r.nodes.arm_display import ArmDisplay
from robot_2r.nodes.bag_recorder import BagRecorder
from robot_2r.nodes.contact_emulator import ContactEmulator
from robot_2r.nodes.impedance_controller import ImpedanceController
from robot_2r.nodes.plant import Plant
from robot_2r.nodes.trajectory_generator import TrajectoryGenerator

NODE_CLASSES = {
    'plant': Plant,
    'trajectory_generator': TrajectoryGenerator,
    'impedance_controller': ImpedanceController,
    'contact_emulator': ContactEmulator,
    'arm_display': ArmDisplay,
    'bag_recorder': BagRecorder,
}
