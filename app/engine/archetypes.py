"""Archetypes of construction robots and construction tasks (data of the scenario generator).

:data:`ARCHETYPES` are classes of robot with the ranges of their traits, from the
specifications of machines of that class (compact crawler and truck cranes, heavy mobile
manipulators with vacuum lifters, AGV/SPMT module transporters, autonomous compact track
loaders, RTK survey drones and legged scanning rovers, drilling/bolting robots, crawler
welding robots). Every trait is an attribute of the default vocabulary of
:mod:`app.engine.profiles` (:data:`TRAITS`), so a generated scenario declares no
``attributes``.

:data:`TASK_TYPES` are the tasks of setting prefabricated modules, in build order
(survey → level → transport → place floor → walls → roof → fasten → weld → inspect),
each with the fixed requirements every task of the type has; the number thresholds of a
task come from its site (see :mod:`app.engine.scenarios`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from .profiles import DEFAULT_TERRAIN

TERRAIN_LEVELS: tuple[str, ...] = tuple(DEFAULT_TERRAIN.levels)

# --------------------------------------------------------------------------- robots

# Attributes every robot has, in document order. Numbers: (low, high, rounding step).
TRAITS: tuple[str, ...] = (
    "payload_kg", "reach_m", "lift_height_m", "terrain", "speed_m_s", "endurance_h", "footprint_m2",
    "weight_kg", "precision_mm", "pushing_force_kn", "max_wind_m_s", "gradeability_pct",
    "tools", "sensors", "certifications", "anchoring", "outdoor",
)
NUMBER_TRAITS: tuple[str, ...] = (
    "payload_kg", "reach_m", "lift_height_m", "speed_m_s", "endurance_h", "footprint_m2",
    "weight_kg", "precision_mm", "pushing_force_kn", "max_wind_m_s", "gradeability_pct",
)


@dataclass(frozen=True)
class Archetype:
    """A class of construction robot with the ranges of its traits.

    ``numbers`` maps every attribute of :data:`NUMBER_TRAITS` to ``(low, high, step)``;
    a value is drawn uniformly and rounded to ``step``. ``terrain`` lists
    ``(level, probability)``; the ``*_maybe`` tuples list ``(name, probability)`` of
    optional tools, sensors and certifications; ``anchoring`` and ``outdoor`` are the
    probabilities of ``true``.
    """

    key: str
    label: str
    prefix: str
    numbers: dict[str, tuple[float, float, float]]
    terrain: tuple[tuple[str, float], ...]
    tools: tuple[str, ...] = ()
    tools_maybe: tuple[tuple[str, float], ...] = ()
    sensors: tuple[str, ...] = ()
    sensors_maybe: tuple[tuple[str, float], ...] = ()
    certifications: tuple[str, ...] = ()
    certifications_maybe: tuple[tuple[str, float], ...] = ()
    anchoring: float = 0.0
    outdoor: float = 1.0
    summary: str = ""


def _nums(**ranges: tuple[float, float, float]) -> dict[str, tuple[float, float, float]]:
    assert set(ranges) == set(NUMBER_TRAITS), set(NUMBER_TRAITS) ^ set(ranges)
    return {k: ranges[k] for k in NUMBER_TRAITS}


ARCHETYPES: dict[str, Archetype] = {a.key: a for a in (
    Archetype(
        "mobile_crane", "Mobile crane", "crane",
        _nums(payload_kg=(3000, 12000, 100), reach_m=(8, 22, 0.5), lift_height_m=(10, 30, 0.5),
              speed_m_s=(0.3, 1.0, 0.05), endurance_h=(8, 12, 0.5), footprint_m2=(10, 30, 0.5),
              weight_kg=(8000, 40000, 500), precision_mm=(20, 50, 5), pushing_force_kn=(0, 0, 1),
              max_wind_m_s=(9, 14, 0.5), gradeability_pct=(15, 30, 1)),
        (("flat", 0.4), ("uneven", 0.6)),
        tools=("hook",), tools_maybe=(("spreader_beam", 0.7),),
        sensors=("load_cell", "anemometer"), sensors_maybe=(("rgb_camera", 0.6), ("gnss", 0.3)),
        certifications=("lifting_ops",), summary="crawler or truck crane that sets modules and cassettes from a crane pad",
    ),
    Archetype(
        "mobile_manipulator", "Mobile manipulator", "manip",
        _nums(payload_kg=(150, 900, 10), reach_m=(1.5, 4.0, 0.1), lift_height_m=(2.5, 5.0, 0.1),
              speed_m_s=(0.5, 1.5, 0.05), endurance_h=(4, 8, 0.5), footprint_m2=(1.5, 5, 0.1),
              weight_kg=(800, 4000, 50), precision_mm=(1, 5, 0.5), pushing_force_kn=(0.5, 3, 0.1),
              max_wind_m_s=(10, 16, 0.5), gradeability_pct=(10, 25, 1)),
        (("flat", 0.5), ("uneven", 0.5)),
        tools=("gripper",), tools_maybe=(("vacuum_lifter", 0.7), ("bolt_driver", 0.4), ("drill", 0.3)),
        sensors=("rgb_camera", "force_torque"), sensors_maybe=(("lidar", 0.7), ("depth_camera", 0.5)),
        certifications_maybe=(("lifting_ops", 0.3),), anchoring=0.2, outdoor=0.8,
        summary="tracked base with an arm and a vacuum lifter for panels and fixings",
    ),
    Archetype(
        "module_transporter", "Module transporter", "agv",
        _nums(payload_kg=(2000, 25000, 100), reach_m=(0, 0, 0.1), lift_height_m=(0.3, 1.2, 0.1),
              speed_m_s=(0.5, 1.5, 0.05), endurance_h=(6, 10, 0.5), footprint_m2=(6, 20, 0.5),
              weight_kg=(3000, 15000, 500), precision_mm=(10, 30, 5), pushing_force_kn=(0, 0, 1),
              max_wind_m_s=(15, 20, 0.5), gradeability_pct=(5, 12, 1)),
        (("flat", 0.3), ("uneven", 0.5), ("rough", 0.2)),
        tools=("lift_deck",), sensors=("lidar", "gnss"), sensors_maybe=(("rgb_camera", 0.5),),
        summary="AGV or self-propelled modular transporter with a lifting deck",
    ),
    Archetype(
        "pushing_robot", "Pushing robot", "dozer",
        _nums(payload_kg=(500, 1500, 50), reach_m=(1.5, 3.0, 0.1), lift_height_m=(2.5, 3.5, 0.1),
              speed_m_s=(0.8, 2.5, 0.05), endurance_h=(6, 10, 0.5), footprint_m2=(3, 8, 0.5),
              weight_kg=(3000, 12000, 250), precision_mm=(10, 30, 5), pushing_force_kn=(20, 120, 5),
              max_wind_m_s=(15, 20, 0.5), gradeability_pct=(30, 45, 1)),
        (("uneven", 0.2), ("rough", 0.8)),
        tools=("pusher_blade",), tools_maybe=(("bucket", 0.6), ("compactor", 0.3)),
        sensors=("gnss", "lidar"), sensors_maybe=(("rgb_camera", 0.5),),
        summary="autonomous compact track loader or dozer with GNSS grade control, for levelling by push manipulation",
    ),
    Archetype(
        "survey_drone", "Survey drone", "drone",
        _nums(payload_kg=(0.5, 3, 0.1), reach_m=(0, 0, 0.1), lift_height_m=(30, 60, 1),
              speed_m_s=(5, 15, 0.5), endurance_h=(0.4, 0.8, 0.05), footprint_m2=(0.3, 1.5, 0.1),
              weight_kg=(1, 10, 0.5), precision_mm=(20, 50, 5), pushing_force_kn=(0, 0, 1),
              max_wind_m_s=(8, 12, 0.5), gradeability_pct=(100, 100, 1)),
        (("rough", 1.0),),
        sensors=("rgb_camera", "gnss"), sensors_maybe=(("lidar", 0.5), ("thermal_camera", 0.4)),
        certifications=("uav_flight",), summary="multirotor with RTK GNSS for photogrammetry and lidar scans",
    ),
    Archetype(
        "survey_rover", "Survey rover", "rover",
        _nums(payload_kg=(5, 15, 0.5), reach_m=(0, 1.0, 0.1), lift_height_m=(0.5, 1.0, 0.1),
              speed_m_s=(1.0, 1.6, 0.05), endurance_h=(1.5, 4, 0.5), footprint_m2=(0.5, 1.0, 0.1),
              weight_kg=(30, 80, 1), precision_mm=(5, 20, 1), pushing_force_kn=(0, 0, 1),
              max_wind_m_s=(14, 20, 0.5), gradeability_pct=(30, 40, 1)),
        (("uneven", 0.3), ("rough", 0.7)),
        sensors=("lidar", "rgb_camera"), sensors_maybe=(("gnss", 0.7), ("thermal_camera", 0.5), ("ultrasonic", 0.2)),
        summary="legged or wheeled rover carrying a laser scanner",
    ),
    Archetype(
        "anchoring_robot", "Anchoring robot", "anchor",
        _nums(payload_kg=(50, 300, 10), reach_m=(1.5, 4.5, 0.1), lift_height_m=(2.5, 5.5, 0.1),
              speed_m_s=(0.3, 1.0, 0.05), endurance_h=(4, 8, 0.5), footprint_m2=(1, 3, 0.1),
              weight_kg=(500, 3000, 50), precision_mm=(1, 3, 0.5), pushing_force_kn=(1, 5, 0.5),
              max_wind_m_s=(12, 18, 0.5), gradeability_pct=(10, 20, 1)),
        (("flat", 0.5), ("uneven", 0.5)),
        tools=("drill", "bolt_driver", "anchor_setter"), sensors=("rgb_camera",), sensors_maybe=(("lidar", 0.6),),
        anchoring=1.0, summary="drilling and bolting robot that sets anchors and fastens modules and hold-downs",
    ),
    Archetype(
        "welding_robot", "Welding robot", "welder",
        _nums(payload_kg=(20, 100, 5), reach_m=(0.8, 2.0, 0.1), lift_height_m=(1.5, 3.0, 0.1),
              speed_m_s=(0.2, 0.8, 0.05), endurance_h=(4, 8, 0.5), footprint_m2=(0.5, 2, 0.1),
              weight_kg=(100, 800, 10), precision_mm=(0.3, 1.5, 0.1), pushing_force_kn=(0, 0, 1),
              max_wind_m_s=(4, 9, 0.5), gradeability_pct=(10, 20, 1)),
        (("flat", 0.6), ("uneven", 0.4)),
        tools=("welder",), tools_maybe=(("grinder", 0.5),),
        sensors=("seam_tracker", "rgb_camera"), sensors_maybe=(("thermal_camera", 0.5), ("ultrasonic", 0.3)),
        certifications=("hot_work",), outdoor=0.8, summary="crawler welding robot with seam tracking for inter-module connection plates",
    ),
)}

# The seven fleet roles; "survey" is a drone or a rover (even odds).
ROLE_ORDER: tuple[str, ...] = (
    "mobile_crane", "mobile_manipulator", "module_transporter", "pushing_robot", "survey", "anchoring_robot", "welding_robot",
)
ROLE_WEIGHTS: dict[str, float] = {
    "mobile_crane": 0.12, "mobile_manipulator": 0.20, "module_transporter": 0.16, "pushing_robot": 0.10,
    "survey": 0.12, "anchoring_robot": 0.16, "welding_robot": 0.14,
}


# --------------------------------------------------------------------------- task types


@dataclass(frozen=True)
class TaskType:
    """A task archetype: its fixed hard requirements, soft preferences, time and wording.

    ``fixed`` are the set, boolean and ordinal requirements (document form) every task
    of the type has; number thresholds are added per task from its site. ``duration`` is
    a range of time steps (one step = one cell move), ``priority`` the base priority (a
    task gets it −1, +0 or +1). ``text`` is the description, formatted with the task's
    module, bay, storey… and its number thresholds by attribute name.
    """

    key: str
    label: str
    fixed: dict[str, Any]
    soft: dict[str, Any]
    duration: tuple[int, int]
    priority: int
    text: str


TASK_TYPES: dict[str, TaskType] = {t.key: t for t in (
    TaskType("site_survey", "Site survey",
             {"sensors": {"all_of": ["gnss"], "any_of": ["lidar", "rgb_camera"]}, "terrain": {"min": "uneven"}, "outdoor": True},
             {"precision_mm": {"max": 20, "hard": False}}, (12, 30), 8,
             "Survey section {section} ({bays} from bay {bay}) and check the pad levels against the design."),
    TaskType("level_ground", "Level bay",
             {"tools": {"all_of": ["pusher_blade"]}, "sensors": {"all_of": ["gnss"]}, "terrain": {"min": "uneven"}, "outdoor": True},
             {"weight_kg": {"min": 5000, "hard": False}}, (15, 40), 7,
             "Level the pad of bay {bay} to ±{precision_mm:g} mm by push manipulation."),
    TaskType("transport_module", "Transport module",
             {"tools": {"all_of": ["lift_deck"]}, "terrain": {"min": "uneven"}, "outdoor": True},
             {"speed_m_s": {"min": 1.0, "hard": False}}, (6, 15), 6,
             "Carry module {module} ({payload_kg:g} kg) from its laydown slot to the crane pad of bay {bay}."),
    TaskType("place_floor_module", "Place floor module",
             {"tools": {"any_of": ["hook", "spreader_beam"]}, "certifications": {"all_of": ["lifting_ops"]}},
             {"precision_mm": {"max": 30, "hard": False}}, (10, 20), 6,
             "Set the floor module of {module} ({payload_kg:g} kg) in bay {bay}, storey {storey}, from the crane pad."),
    TaskType("place_wall_panel", "Place wall panel",
             {"tools": {"any_of": ["vacuum_lifter", "gripper", "hook"]}},
             {"speed_m_s": {"min": 0.5, "hard": False}}, (6, 12), 5,
             "Stand wall panel {wall} of {module} ({payload_kg:g} kg) on storey {storey} of bay {bay} and hold it plumb."),
    TaskType("place_roof", "Place roof cassette",
             {"tools": {"any_of": ["hook", "spreader_beam"]}, "certifications": {"all_of": ["lifting_ops"]}},
             {"precision_mm": {"max": 30, "hard": False}}, (8, 16), 5,
             "Set the roof cassette of {module} ({payload_kg:g} kg) on bay {bay}, storey {storey}."),
    TaskType("fasten_anchor", "Fasten and anchor",
             {"tools": {"all_of": ["bolt_driver"]}, "anchoring": True},
             {"weight_kg": {"min": 800, "hard": False}}, (6, 14), 7,
             "Bolt module {module} to {onto} and fit the hold-downs against wind uplift."),
    TaskType("weld_joint", "Weld joint",
             {"tools": {"all_of": ["welder"]}, "certifications": {"all_of": ["hot_work"]}},
             {"endurance_h": {"min": 6, "hard": False}}, (8, 20), 4,
             "Weld the connection plates between {partner} and {module} (storey {storey})."),
    TaskType("inspect", "Inspect",
             {"sensors": {"all_of": ["rgb_camera"], "any_of": ["lidar", "thermal_camera", "ultrasonic"]}},
             {"footprint_m2": {"max": 2, "hard": False}}, (4, 10), 3,
             "Inspect module {module}: fixings, seals and weld seams, with photos and a scan for the record."),
)}

# Tasks described only in words: (the archetype it stands for, text, priority). The text
# is formatted with {modules} (one or two placed modules), {module}, {bay} and {gust}.
FREE_TEXT: tuple[tuple[str, str, int], ...] = (
    ("fasten_anchor", "Anchor the modules placed today ({modules}) before tonight's storm; gusts to {gust:g} m/s are forecast.", 9),
    ("inspect", "Check the connections of {modules} for cracks after the frost last night and tell us whether they need rework.", 5),
    ("level_ground", "The pad under bay {bay} settled in the rain; re-grade it so the next module sits flat.", 7),
    ("transport_module", "Bring the spare bathroom pod for {module} from the laydown area to its bay before the crane arrives.", 6),
    ("place_wall_panel", "Hold the replacement wall panel of {module} plumb while it is fixed; the first one cracked in transit.", 5),
    ("site_survey", "Go round the fenced compounds and tell us whether the excavation has flooded.", 6),
    ("weld_joint", "Tack the loose lifting lug on {module} before it is lifted again.", 4),
)


def meets_fixed(caps: dict[str, Any], fixed: dict[str, Any]) -> bool:
    """Whether raw capabilities meet the fixed requirements of a :class:`TaskType`.

    Only the forms :data:`TASK_TYPES` uses: set ``all_of``/``any_of``, boolean equality
    and an ordinal ``min`` on terrain. (The suitability stage judges the general case.)
    """
    for attr, req in fixed.items():
        value = caps.get(attr)
        if isinstance(req, bool):
            if value is not req:
                return False
        elif attr == "terrain":
            if value not in TERRAIN_LEVELS or TERRAIN_LEVELS.index(value) < TERRAIN_LEVELS.index(req["min"]):
                return False
        else:
            have = set(value or ())
            if not set(req.get("all_of", ())) <= have:
                return False
            if req.get("any_of") and not set(req["any_of"]) & have:
                return False
    return True


