"""Reference numbers typed from the sources, independent of the library's files.

Shared by the tests so that each number is typed once. Sources: model.md
section 6 (vector A), the article's Table 1 (bounds) and Table 2 (front-left
corner with M/4), and one interior design used as synthetic truth.
"""

#: model.md section 6: vector A's design ...
VECTOR_A = {
    "initial_pressure": 5e5,
    "bag_diameter": 0.15,
    "bag_height": 0.2,
    "reservoir_volume": 0.02,
    "pipe_length": 2.0,
    "pipe_diameter": 0.01,
}
#: ... and its constants (friction factor 0.03, no bends).
CONSTANTS_A = {
    "polytropic_index": 1.4,
    "gas_constant": 287.05,
    "temperature": 293.15,
    "atmospheric_pressure": 101325.0,
    "flow_exponent": 2.0,
    "friction_factor": 0.03,
    "contraction_loss": 0.5,
    "enlargement_loss": 1.0,
    "bend_count": 0,
    "bend_loss": 0.3,
}
#: Table 2, front-left corner, sprung mass M/4, zeta = 0.1 on every term (model.md section 1).
FRONT_LEFT_QUARTER = {
    "sprung_mass": 365.0,
    "unsprung_mass": 40.0,
    "spring_stiffness": 19960.0,
    "damping_coefficient": 1290.0,
    "tyre_stiffness": 175500.0,
    "tyre_damping_coefficient": 14.6,
    "spring_nonlinearity": 0.1,
    "damper_nonlinearity": 0.1,
    "tyre_spring_nonlinearity": 0.1,
    "tyre_damper_nonlinearity": 0.1,
}
#: Table 1 of the article (SI, pressure absolute).
TABLE1 = {
    "initial_pressure": (1e5, 7e5),
    "bag_diameter": (0.05, 0.2),
    "bag_height": (0.1, 0.75),
    "reservoir_volume": (0.01, 0.3),
    "pipe_length": (1.0, 5.0),
    "pipe_diameter": (0.003, 0.025),
}
#: A design well inside the Table 1 box (no coordinate near a bound): the synthetic truth.
INTERIOR_DESIGN = {
    "initial_pressure": 4e5,
    "bag_diameter": 0.16,
    "bag_height": 0.4,
    "reservoir_volume": 0.04,
    "pipe_length": 2.5,
    "pipe_diameter": 0.012,
}
