"""Pure numpy core of robot_2r: no ROS import here (docs/model.md)."""
from robot_2r.model.arm import (
                                ArmParameters,
                                coriolis_matrix,
                                coriolis_vector,
                                external_torque,
                                forward_dynamics,
                                forward_kinematics,
                                gravity_vector,
                                inverse_dynamics,
                                jacobian,
                                kinetic_energy,
                                link_mass_positions,
                                mass_matrix,
                                potential_energy,
                                total_energy,
)
from robot_2r.model.control import ControlTerms, ImpedanceGains, impedance_control
from robot_2r.model.integrate import rk4_step
from robot_2r.model.trajectory import Ellipse, target

__all__ = [
    'ArmParameters', 'forward_kinematics', 'jacobian', 'mass_matrix', 'coriolis_vector',
    'coriolis_matrix', 'gravity_vector', 'forward_dynamics', 'inverse_dynamics',
    'external_torque', 'kinetic_energy', 'potential_energy', 'total_energy',
    'link_mass_positions', 'rk4_step', 'impedance_control', 'ControlTerms', 'ImpedanceGains',
    'Ellipse', 'target',
]
