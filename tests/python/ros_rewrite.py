"""Rewrite a tgm recording (JSON messages, `tgm.*` schemas) as a ROS 2 or ROS 1 rig would record
it.

An independent writer for tests/ros.rs: the messages are serialised by Foxglove's Python
writers, `mcap-ros2-support` (CDR) and `mcap-ros1-support` (ROS 1, through its vendored genpy),
not by anything in tgm, with rig-like types and topics that tests/data/rig.toml maps back onto
the contract (the same map serves both: the field names are the same):

- per participant `/rig/voice/<id>/is_speaking` (`std_msgs/msg/Bool`) and
  `/rig/voice/<id>/features` (`rig_msgs/msg/VoiceFeatures`: float32 `rms`, linear of full scale 1,
  and float32 `pitch`, normalised to 500 Hz, 0 when unvoiced);
- per participant `/rig/heads/<id>/pose` (`geometry_msgs/msg/PoseStamped`, stamped with the log
  time);
- `/rig/robot/gaze_target` (`std_msgs/msg/String`, empty for nobody);
- `/rig/robot/events` (`rig_msgs/msg/RobotEvent`): decisions, actions and topics in the rig's own
  words, told apart by `kind`.

The session facts are not written: the map carries them, as a rig's recordings do not.

`ros4hri` writes ROS 2 as a ROS4HRI rig (REP 155) publishes it, for the built-in map `ros4hri`
(maps/ros4hri.toml): voices and faces have ids of their own (`v<n>`, `f<n>` for person `p<n>`),
which the latched `/humans/persons/<id>/voice_id` and `/face_id` (`std_msgs/msg/String`) link to
the persons; `/humans/voices/<voice>/is_speaking` (`std_msgs/msg/Bool`) and `/features`
(`hri_msgs/msg/AudioFeatures`); each head is the tf frame `face_<face>`, placed on `/tf` in the
frame of a camera that `/tf_static` places in `base_link` (the simulator's world), so tgm must
chain the two to get the head back; the robot's gaze is `/humans/interactions/gazing`
(`hri_msgs/msg/Gaze`, an empty sender for the robot, an empty receiver for nobody). The robot's
events are `/rig/robot/events`, as for `ros2`.

The hri_msgs definitions are ROS4HRI's (github.com/ros4hri/hri_msgs, the ROS 2 branch), written
out here.

`angles` writes ROS 2 as `ros2` does, but each head as `rig_msgs/msg/HeadAngles` on
`/rig/heads/<id>/angles`: the position and the orientation as yaw, pitch and roll in degrees
(intrinsic z-y-x, ROS's roll-pitch-yaw), worked out here from the quaternion.

`rig-json` writes what a lab logging its own JSON records: the topics and fields of `ros2`, as JSON
messages under the rig's own schema names (`rig.VoiceFeatures`, ...) with JSON Schemas
(`jsonschema`), by the `mcap` package's plain writer; times are `{"sec", "nanosec"}` objects.

`bt` writes ROS 2 as `ros2` does, but the robot's decisions as a behaviour tree logs them: a
`nav2_msgs/msg/BehaviorTreeLog` on `/behavior_tree_log` whose `event_log` holds the status
changes of one tick, the decision node (`DecideAfterRobotTurn` or `DecideAfterParticipantTurn`)
going to RUNNING among others; each robot action is a tick too, with no decision node in it.

Usage: python3 ros_rewrite.py ros2|ros1|ros4hri|angles|rig-json|bt IN.mcap OUT.mcap
"""

import math

import json
import sys

from mcap.reader import make_reader

SEPARATOR = "=" * 80 + "\n"

BOOL = "bool data\n"
STRING = "string data\n"
VOICE = "float32 rms\nfloat32 pitch\n"
POSE_STAMPED = (
    "std_msgs/Header header\ngeometry_msgs/Pose pose\n"
    + SEPARATOR
    + "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n"
    + SEPARATOR
    + "MSG: geometry_msgs/Pose\nPoint position\nQuaternion orientation\n"
    + SEPARATOR
    + "MSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z\n"
    + SEPARATOR
    + "MSG: geometry_msgs/Quaternion\nfloat64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"
)
# A bounded string (ROS 2 only) and a fixed array, so the test covers both.
ROBOT_EVENT = (
    "builtin_interfaces/Time stamp\nstring<=16 kind\nstring reason\nstring target\n"
    "string action\nstring utterance\nstring question\nuint8[4] spare\n"
)

# ROS 1 spells the header and the time its own way (`Header` has a `seq`, `time` is built in).
ROS1_POSE_STAMPED = (
    "Header header\ngeometry_msgs/Pose pose\n"
    + SEPARATOR
    + "MSG: std_msgs/Header\nuint32 seq\ntime stamp\nstring frame_id\n"
    + SEPARATOR
    + "MSG: geometry_msgs/Pose\nPoint position\nQuaternion orientation\n"
    + SEPARATOR
    + "MSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z\n"
    + SEPARATOR
    + "MSG: geometry_msgs/Quaternion\nfloat64 x\nfloat64 y\nfloat64 z\nfloat64 w\n"
)
ROS1_ROBOT_EVENT = (
    "time stamp\nstring kind\nstring reason\nstring target\n"
    "string action\nstring utterance\nstring question\nuint8[4] spare\n"
)

AUDIO_FEATURES = "float32 zcr\nfloat32 rms\nfloat32 pitch\nfloat32 hnr\nfloat32[] mfcc\n"
HEADER = "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n"
GAZE = "std_msgs/Header header\nstring sender\nstring receiver\n" + SEPARATOR + HEADER
TF_MESSAGE = (
    "geometry_msgs/TransformStamped[] transforms\n"
    + SEPARATOR
    + "MSG: geometry_msgs/TransformStamped\nstd_msgs/Header header\nstring child_frame_id\n"
    "geometry_msgs/Transform transform\n"
    + SEPARATOR
    + HEADER
    + SEPARATOR
    + "MSG: geometry_msgs/Transform\nVector3 translation\nQuaternion rotation\n"
    + SEPARATOR
    + "MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n"
    + SEPARATOR
    + "MSG: geometry_msgs/Quaternion\nfloat64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"
)

DEFINITIONS = {
    "ros2": {
        "bool": ("std_msgs/msg/Bool", BOOL),
        "string": ("std_msgs/msg/String", STRING),
        "voice": ("rig_msgs/msg/VoiceFeatures", VOICE),
        "pose": ("geometry_msgs/msg/PoseStamped", POSE_STAMPED),
        "event": ("rig_msgs/msg/RobotEvent", ROBOT_EVENT),
    },
    "ros1": {
        "bool": ("std_msgs/Bool", BOOL),
        "string": ("std_msgs/String", STRING),
        "voice": ("rig_msgs/VoiceFeatures", VOICE),
        "pose": ("geometry_msgs/PoseStamped", ROS1_POSE_STAMPED),
        "event": ("rig_msgs/RobotEvent", ROS1_ROBOT_EVENT),
    },
}


class Ros2:
    def __init__(self, output):
        from mcap_ros2.writer import Writer

        self.writer = Writer(output)
        self.schemas = {
            key: self.writer.register_msgdef(name, text)
            for key, (name, text) in DEFINITIONS["ros2"].items()
        }

    def write(self, topic, schema, message, log_time):
        self.writer.write_message(
            topic, self.schemas[schema], message, log_time=log_time, publish_time=log_time
        )

    def finish(self):
        self.writer.finish()


HEAD_ANGLES = (
    "std_msgs/Header header\ngeometry_msgs/Point position\nfloat64 yaw\nfloat64 pitch\n"
    "float64 roll\n"
    + SEPARATOR
    + "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n"
    + SEPARATOR
    + "MSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z\n"
)


# nav2_msgs as ROS 2 Humble defines them.
BEHAVIOR_TREE_LOG = (
    "builtin_interfaces/Time timestamp\nBehaviorTreeStatusChange[] event_log\n"
    + SEPARATOR
    + "MSG: nav2_msgs/BehaviorTreeStatusChange\nbuiltin_interfaces/Time timestamp\n"
    "string node_name\nstring previous_status\nstring current_status\n"
)
DECISION_NODES = {"robot_turn": "DecideAfterRobotTurn", "participant_turn": "DecideAfterParticipantTurn"}


class BehaviorTree(Ros2):
    """ROS 2 with the decisions in a behaviour tree's log."""

    def __init__(self, output):
        super().__init__(output)
        self.schemas["bt"] = self.writer.register_msgdef("nav2_msgs/msg/BehaviorTreeLog", BEHAVIOR_TREE_LOG)


def tick(log_time, changes):
    """A BehaviorTreeLog of one tick: (node, previous, current) status changes."""
    return {
        "timestamp": stamp(log_time),
        "event_log": [
            {"timestamp": stamp(log_time), "node_name": node, "previous_status": previous, "current_status": current}
            for node, previous, current in changes
        ],
    }


class Angles(Ros2):
    """ROS 2 with heads as angles."""

    def __init__(self, output):
        super().__init__(output)
        self.schemas["angles"] = self.writer.register_msgdef("rig_msgs/msg/HeadAngles", HEAD_ANGLES)


def yaw_pitch_roll(q):
    """The intrinsic z-y-x angles (degrees) of the rotation of quaternion q = [x, y, z, w]
    (normalised first: the recording's quaternions carry a few digits)."""
    norm = math.sqrt(sum(c * c for c in q))
    x, y, z, w = (c / norm for c in q)
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    return [math.degrees(angle) for angle in (yaw, pitch, roll)]


TIME_SCHEMA = {
    "type": "object",
    "properties": {"sec": {"type": "integer"}, "nanosec": {"type": "integer"}},
}
XYZ = {"type": "object", "properties": {axis: {"type": "number"} for axis in "xyz"}}
JSON_SCHEMAS = {
    "bool": ("rig.Bool", {"type": "object", "properties": {"data": {"type": "boolean"}}}),
    "string": ("rig.String", {"type": "object", "properties": {"data": {"type": "string"}}}),
    "voice": (
        "rig.VoiceFeatures",
        {"type": "object", "properties": {"rms": {"type": "number"}, "pitch": {"type": "number"}}},
    ),
    "pose": (
        "rig.HeadPose",
        {
            "type": "object",
            "properties": {
                "header": {
                    "type": "object",
                    "properties": {"stamp": TIME_SCHEMA, "frame_id": {"type": "string"}},
                },
                "pose": {
                    "type": "object",
                    "properties": {
                        "position": XYZ,
                        "orientation": {
                            "type": "object",
                            "properties": {axis: {"type": "number"} for axis in "xyzw"},
                        },
                    },
                },
            },
        },
    ),
    "event": (
        "rig.RobotEvent",
        {
            "type": "object",
            "properties": {
                "stamp": TIME_SCHEMA,
                **{
                    name: {"type": "string"}
                    for name in ("kind", "reason", "target", "action", "utterance", "question")
                },
                "spare": {"type": "array", "items": {"type": "integer"}},
            },
        },
    ),
}


class Json:
    """The rig's own JSON, through the `mcap` package's writer."""

    def __init__(self, output):
        from mcap.writer import Writer

        self.writer = Writer(output)
        self.writer.start()
        self.schemas = {
            key: self.writer.register_schema(name, "jsonschema", json.dumps(schema).encode())
            for key, (name, schema) in JSON_SCHEMAS.items()
        }
        self.channels = {}

    def write(self, topic, schema, message, log_time):
        if topic not in self.channels:
            self.channels[topic] = self.writer.register_channel(topic, "json", self.schemas[schema])
        data = json.dumps(message).encode()
        self.writer.add_message(self.channels[topic], log_time, data, log_time)

    def finish(self):
        self.writer.finish()


class Ros4hri(Ros2):
    """ROS 2 with ROS4HRI's types registered beside the rig's."""

    def __init__(self, output):
        super().__init__(output)
        for key, name, text in [
            ("features", "hri_msgs/msg/AudioFeatures", AUDIO_FEATURES),
            ("gaze", "hri_msgs/msg/Gaze", GAZE),
            ("tf", "tf2_msgs/msg/TFMessage", TF_MESSAGE),
        ]:
            self.schemas[key] = self.writer.register_msgdef(name, text)


# The camera: at (0.4, -0.3, 1.1) in base_link, turned 30 degrees about z and tilted down 10
# degrees (a rotation about its own y), so that every head's transform differs from its pose.
def quaternion_about(axis, angle):
    half = angle / 2.0
    return [c * math.sin(half) for c in axis] + [math.cos(half)]


def multiply(a, b):
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return [
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ]


def rotate(q, v):
    """v rotated by the unit quaternion q, as the matrix of q times v."""
    x, y, z, w = q
    matrix = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ]
    return [sum(row[i] * v[i] for i in range(3)) for row in matrix]


CAMERA_TRANSLATION = [0.4, -0.3, 1.1]
CAMERA_ROTATION = multiply(
    quaternion_about([0.0, 0.0, 1.0], math.radians(30)),
    quaternion_about([0.0, 1.0, 0.0], math.radians(10)),
)


def in_camera(position, orientation):
    """A pose in base_link as the camera sees it: the camera's inverse, then the pose."""
    conjugate = [-CAMERA_ROTATION[0], -CAMERA_ROTATION[1], -CAMERA_ROTATION[2], CAMERA_ROTATION[3]]
    offset = [p - c for p, c in zip(position, CAMERA_TRANSLATION)]
    return rotate(conjugate, offset), multiply(conjugate, orientation)


def transform(parent, child, translation, rotation, log_time):
    return {
        "header": {"stamp": stamp(log_time), "frame_id": parent},
        "child_frame_id": child,
        "transform": {
            "translation": dict(zip("xyz", translation)),
            "rotation": dict(zip("xyzw", rotation)),
        },
    }


def voice(person):
    return "v" + person[1:]


def face(person):
    return "f" + person[1:]


class Ros1:
    """Messages as genpy objects made from the definitions, serialised by genpy."""

    def __init__(self, output):
        from mcap_ros1._vendor.genpy.dynamic import generate_dynamic
        from mcap_ros1.writer import Writer

        self.writer = Writer(output)
        self.classes = {
            key: generate_dynamic(name, text)[name]
            for key, (name, text) in DEFINITIONS["ros1"].items()
        }

    def write(self, topic, schema, message, log_time):
        instance = self.classes[schema]()
        fill(instance, ros1_fields(message))
        self.writer.write_message(topic, instance, log_time=log_time, publish_time=log_time)

    def finish(self):
        self.writer.finish()


def ros1_fields(message):
    """ROS 2 field names as ROS 1 has them: `sec`/`nanosec` are `secs`/`nsecs`."""
    if not isinstance(message, dict):
        return message
    if set(message) == {"sec", "nanosec"}:
        return {"secs": message["sec"], "nsecs": message["nanosec"]}
    return {name: ros1_fields(value) for name, value in message.items()}


def fill(instance, fields):
    for name, value in fields.items():
        if isinstance(value, dict):
            fill(getattr(instance, name), value)
        else:
            setattr(instance, name, bytes(value) if name == "spare" else value)

REASONS = {"robot_turn": "robot", "participant_turn": "human"}
ACTIONS = {
    "look": "look_at",
    "opinion": "ask_opinion",
    "ideas": "ask_ideas",
    "concerns": "ask_concerns",
    "topic": "new_topic",
}


def stamp(log_time):
    return {"sec": log_time // 1_000_000_000, "nanosec": log_time % 1_000_000_000}


def main(ros, source, destination):
    with open(source, "rb") as input_file, open(destination, "wb") as output_file:
        reader = make_reader(input_file)
        flavours = {"ros2": Ros2, "ros1": Ros1, "ros4hri": Ros4hri, "angles": Angles, "rig-json": Json, "bt": BehaviorTree}
        writer = flavours[ros](output_file)
        write = writer.write
        hri = ros == "ros4hri"
        roster = []
        for record in reader.iter_metadata():
            if record.name == "tgm.session":
                roster = record.metadata["participants"].split(",")
        started = False

        def event(log_time, **fields):
            message = {
                "stamp": stamp(log_time),
                "kind": "",
                "reason": "",
                "target": "",
                "action": "",
                "utterance": "",
                "question": "",
                "spare": [0, 0, 0, 0],
            }
            message.update(fields)
            write("/rig/robot/events", "event", message, log_time)

        for schema, _channel, message in reader.iter_messages(log_time_order=False):
            payload = json.loads(message.data)
            time = message.log_time
            if hri and not started:
                started = True
                for person in roster:
                    for kind, rig_id in (("voice_id", voice(person)), ("face_id", face(person))):
                        write(f"/humans/persons/{person}/{kind}", "string", {"data": rig_id}, time)
                static = transform("base_link", "camera", CAMERA_TRANSLATION, CAMERA_ROTATION, time)
                write("/tf_static", "tf", {"transforms": [static]}, time)
            if hri and schema.name == "tgm.AudioFeatures":
                person = voice(payload["participant"])
                write(f"/humans/voices/{person}/is_speaking", "bool", {"data": payload["speaking"]}, time)
                pitch = payload["pitch"]
                features = {
                    "zcr": 0.0,
                    "rms": 10.0 ** (payload["energy"] / 20.0),
                    "pitch": 0.0 if pitch is None else pitch / 500.0,
                    "hnr": 0.0,
                    "mfcc": [],
                }
                write(f"/humans/voices/{person}/features", "features", features, time)
            elif hri and schema.name == "tgm.HeadPoses":
                transforms = []
                for head in payload["heads"]:
                    position = [head["position"][axis] for axis in "xyz"]
                    orientation = [head["orientation"][axis] for axis in "xyzw"]
                    translation, rotation = in_camera(position, orientation)
                    child = "face_" + face(head["participant"])
                    transforms.append(transform("camera", child, translation, rotation, time))
                write("/tf", "tf", {"transforms": transforms}, time)
            elif hri and schema.name == "tgm.RobotGaze":
                gaze = {
                    "header": {"stamp": stamp(time), "frame_id": ""},
                    "sender": "",
                    "receiver": payload["target"] or "",
                }
                write("/humans/interactions/gazing", "gaze", gaze, time)
            elif schema.name == "tgm.AudioFeatures":
                person = payload["participant"]
                write(f"/rig/voice/{person}/is_speaking", "bool", {"data": payload["speaking"]}, time)
                pitch = payload["pitch"]
                features = {
                    "rms": 10.0 ** (payload["energy"] / 20.0),
                    "pitch": 0.0 if pitch is None else pitch / 500.0,
                }
                write(f"/rig/voice/{person}/features", "voice", features, time)
            elif ros == "angles" and schema.name == "tgm.HeadPoses":
                for head in payload["heads"]:
                    orientation = [head["orientation"][axis] for axis in "xyzw"]
                    yaw, pitch, roll = yaw_pitch_roll(orientation)
                    angles = {
                        "header": {"stamp": stamp(time), "frame_id": "world"},
                        "position": head["position"],
                        "yaw": yaw,
                        "pitch": pitch,
                        "roll": roll,
                    }
                    write(f"/rig/heads/{head['participant']}/angles", "angles", angles, time)
            elif schema.name == "tgm.HeadPoses":
                for head in payload["heads"]:
                    pose = {
                        "header": {"stamp": stamp(time), "frame_id": "world"},
                        "pose": {"position": head["position"], "orientation": head["orientation"]},
                    }
                    write(f"/rig/heads/{head['participant']}/pose", "pose", pose, time)
            elif schema.name == "tgm.RobotGaze":
                target = payload["target"] or ""
                write("/rig/robot/gaze_target", "string", {"data": target}, time)
            elif ros == "bt" and schema.name == "tgm.DecisionPoint":
                changes = [
                    ("Moderate", "IDLE", "RUNNING"),
                    ("WaitForTurnEnd", "RUNNING", "SUCCESS"),
                    (DECISION_NODES[payload["reason"]], "IDLE", "RUNNING"),
                ]
                write("/behavior_tree_log", "bt", tick(time, changes), time)
            elif schema.name == "tgm.DecisionPoint":
                event(time, kind="decision", reason=REASONS[payload["reason"]])
            elif schema.name == "tgm.RobotAction":
                if ros == "bt":
                    # A tick with no decision node in it: the decision node finishing.
                    changes = [(DECISION_NODES["robot_turn"], "RUNNING", "SUCCESS"), ("Speak", "IDLE", "RUNNING")]
                    write("/behavior_tree_log", "bt", tick(time, changes), time)
                event(
                    time,
                    kind="action",
                    target=payload["who"],
                    action=ACTIONS[payload["what"]],
                    utterance=payload["utterance"] or "",
                )
            elif schema.name == "tgm.Topic":
                event(time, kind="topic", question=payload["question"])
        writer.finish()


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], sys.argv[3])
