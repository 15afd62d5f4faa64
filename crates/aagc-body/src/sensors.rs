//! The six body-worn sensors, in the order used everywhere: left forearm, right forearm, left
//! shank, right shank, head, pelvis (TransPose / DIP order).

/// Number of sensors.
pub const NUM_SENSORS: usize = 6;

/// Index of the pelvis sensor (the reference of normalisation).
pub const PELVIS_SENSOR: usize = 5;

/// Human-readable sensor names, in sensor order.
pub const SENSOR_NAMES: [&str; NUM_SENSORS] = [
    "left_forearm",
    "right_forearm",
    "left_shank",
    "right_shank",
    "head",
    "pelvis",
];

/// Short column labels for tables.
pub const SENSOR_LABELS: [&str; NUM_SENSORS] =
    ["l_arm", "r_arm", "l_leg", "r_leg", "head", "pelvis"];

/// The SMPL joint whose global rotation each sensor measures (and from which its offset hangs).
pub const SENSOR_JOINTS: [usize; NUM_SENSORS] = [18, 19, 4, 5, 15, 0];

/// The graph node that sensor `k < 5` feeds (the pelvis sensor feeds no node: it is the
/// reference frame).
pub const SENSOR_NODES: [usize; NUM_SENSORS - 1] = [13, 14, 3, 4, 10];

/// The contralateral sensor of each sensor.
pub const MIRROR_SENSORS: [usize; NUM_SENSORS] = [1, 0, 3, 2, 4, 5];

/// DIP-IMU raw data columns (of its 17 sensors) that give the six sensors in this order.
pub const DIP_IMU_COLUMNS: [usize; NUM_SENSORS] = [7, 8, 11, 12, 0, 2];
