//! What the simulated robot publishes ([`OutputSample`]) and reads back
//! ([`InputRegisters`]), and how output fields are taken from them.

use std::time::Instant;

use crate::types::{DataType, Value};
use crate::vars::{FIRST_SINGLE_BIT_REGISTER, INPUT_VARIABLE_COUNT, InputVariable, OutputVariable};

/// Identifies one client connection for the lifetime of the server (never reused).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ConnectionId(pub u64);

impl std::fmt::Display for ConnectionId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "#{}", self.0)
    }
}

/// One control period's worth of controller outputs, as the robot publishes them.
///
/// Field names follow the RTDE variables (`actual_TCP_pose` → `actual_tcp_pose`); units
/// are the controller's (rad, rad/s, m, rotation vectors, s since controller start).
/// Joint order is base, shoulder, elbow, wrist 1, wrist 2, wrist 3. Any output variable
/// of the controller's table that has no field here is streamed as zero. The input
/// registers (`input_int_register_N`, …) read as outputs come from the current input
/// table, not from this struct. `Default` is all zeros (`robot_mode` 0 = DISCONNECTED,
/// `safety_mode` 0): set the modes (see [`codes`](crate::server::codes)).
#[derive(Debug, Clone, PartialEq)]
pub struct OutputSample {
    /// `timestamp` \[s\].
    pub timestamp: f64,
    /// `target_q` \[rad\].
    pub target_q: [f64; 6],
    /// `target_qd` \[rad/s\].
    pub target_qd: [f64; 6],
    /// `target_qdd` \[rad/s²\].
    pub target_qdd: [f64; 6],
    /// `target_current` \[A\].
    pub target_current: [f64; 6],
    /// `target_moment` \[N·m\].
    pub target_moment: [f64; 6],
    /// `actual_q` \[rad\].
    pub actual_q: [f64; 6],
    /// `actual_qd` \[rad/s\].
    pub actual_qd: [f64; 6],
    /// `actual_current` \[A\].
    pub actual_current: [f64; 6],
    /// `joint_control_output` \[A\].
    pub joint_control_output: [f64; 6],
    /// `actual_TCP_pose`: x, y, z \[m\], rx, ry, rz (rotation vector) in the base frame.
    pub actual_tcp_pose: [f64; 6],
    /// `actual_TCP_speed` \[m/s, rad/s\].
    pub actual_tcp_speed: [f64; 6],
    /// `actual_TCP_force` \[N, N·m\].
    pub actual_tcp_force: [f64; 6],
    /// `target_TCP_pose`.
    pub target_tcp_pose: [f64; 6],
    /// `target_TCP_speed`.
    pub target_tcp_speed: [f64; 6],
    /// `joint_temperatures` \[°C\].
    pub joint_temperatures: [f64; 6],
    /// `actual_execution_time` \[ms\].
    pub actual_execution_time: f64,
    /// `robot_mode` (see [`codes`](crate::server::codes)).
    pub robot_mode: i32,
    /// `joint_mode`.
    pub joint_mode: [i32; 6],
    /// `safety_mode` (see [`codes`](crate::server::codes)).
    pub safety_mode: i32,
    /// `safety_status` (same codes as `safety_mode`).
    pub safety_status: i32,
    /// `actual_tool_accelerometer` \[m/s²\].
    pub actual_tool_accelerometer: [f64; 3],
    /// `speed_scaling` (0..=1).
    pub speed_scaling: f64,
    /// `target_speed_fraction` (0..=1).
    pub target_speed_fraction: f64,
    /// `actual_momentum`.
    pub actual_momentum: f64,
    /// `actual_main_voltage` \[V\].
    pub actual_main_voltage: f64,
    /// `actual_robot_voltage` \[V\].
    pub actual_robot_voltage: f64,
    /// `actual_robot_current` \[A\].
    pub actual_robot_current: f64,
    /// `actual_joint_voltage` \[V\].
    pub actual_joint_voltage: [f64; 6],
    /// `actual_digital_input_bits`.
    pub actual_digital_input_bits: u64,
    /// `actual_digital_output_bits`.
    pub actual_digital_output_bits: u64,
    /// `runtime_state` (see [`codes`](crate::server::codes)).
    pub runtime_state: u32,
    /// `elbow_position` \[m\].
    pub elbow_position: [f64; 3],
    /// `elbow_velocity` \[m/s\].
    pub elbow_velocity: [f64; 3],
    /// `robot_status_bits` (bit 0 power on, 1 program running, 2 teach button, 3 power
    /// button).
    pub robot_status_bits: u32,
    /// `safety_status_bits` (bits 0–10 normal … stopped due to safety).
    pub safety_status_bits: u32,
    /// `payload` \[kg\].
    pub payload: f64,
    /// `payload_cog` \[m\].
    pub payload_cog: [f64; 3],
    /// `payload_inertia`.
    pub payload_inertia: [f64; 6],
    /// `tcp_offset`.
    pub tcp_offset: [f64; 6],
    /// `ft_raw_wrench`.
    pub ft_raw_wrench: [f64; 6],
    /// `script_control_line`.
    pub script_control_line: u32,
    /// `output_int_register_0` … `_47`.
    pub output_int_registers: [i32; 48],
    /// `output_double_register_0` … `_47`.
    pub output_double_registers: [f64; 48],
    /// Output bit registers 0..=127, bit n = register n (`output_bit_registers0_to_31`,
    /// `…32_to_63`, `output_bit_register_64` … `_127`).
    pub output_bit_registers: u128,
}

impl Default for OutputSample {
    fn default() -> Self {
        OutputSample {
            timestamp: 0.0,
            target_q: [0.0; 6],
            target_qd: [0.0; 6],
            target_qdd: [0.0; 6],
            target_current: [0.0; 6],
            target_moment: [0.0; 6],
            actual_q: [0.0; 6],
            actual_qd: [0.0; 6],
            actual_current: [0.0; 6],
            joint_control_output: [0.0; 6],
            actual_tcp_pose: [0.0; 6],
            actual_tcp_speed: [0.0; 6],
            actual_tcp_force: [0.0; 6],
            target_tcp_pose: [0.0; 6],
            target_tcp_speed: [0.0; 6],
            joint_temperatures: [0.0; 6],
            actual_execution_time: 0.0,
            robot_mode: 0,
            joint_mode: [0; 6],
            safety_mode: 0,
            safety_status: 0,
            actual_tool_accelerometer: [0.0; 3],
            speed_scaling: 0.0,
            target_speed_fraction: 0.0,
            actual_momentum: 0.0,
            actual_main_voltage: 0.0,
            actual_robot_voltage: 0.0,
            actual_robot_current: 0.0,
            actual_joint_voltage: [0.0; 6],
            actual_digital_input_bits: 0,
            actual_digital_output_bits: 0,
            runtime_state: 0,
            elbow_position: [0.0; 3],
            elbow_velocity: [0.0; 3],
            robot_status_bits: 0,
            safety_status_bits: 0,
            payload: 0.0,
            payload_cog: [0.0; 3],
            payload_inertia: [0.0; 6],
            tcp_offset: [0.0; 6],
            ft_raw_wrench: [0.0; 6],
            script_control_line: 0,
            output_int_registers: [0; 48],
            output_double_registers: [0.0; 48],
            output_bit_registers: 0,
        }
    }
}

/// When and by whom an input variable was last written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WriteStamp {
    /// When the data package was applied.
    pub at: Instant,
    /// The connection that sent it.
    pub connection: ConnectionId,
    /// The server-wide count of applied input packages at that write (1 = first).
    pub sequence: u64,
}

/// The controller's input table: every input variable's current value and last write.
///
/// Values persist after the writing client disconnects, as on the controller.
#[derive(Debug, Clone, PartialEq)]
pub struct InputRegisters {
    /// `input_int_register_0` … `_47`.
    pub int_registers: [i32; 48],
    /// `input_double_register_0` … `_47`.
    pub double_registers: [f64; 48],
    /// Input bit registers 0..=127, bit n = register n (words `input_bit_registers0_to_31`,
    /// `…32_to_63` and bits `input_bit_register_64` … `_127`).
    pub bit_registers: u128,
    /// `speed_slider_mask`.
    pub speed_slider_mask: u32,
    /// `speed_slider_fraction`.
    pub speed_slider_fraction: f64,
    /// `standard_digital_output_mask`.
    pub standard_digital_output_mask: u8,
    /// `standard_digital_output`.
    pub standard_digital_output: u8,
    /// `configurable_digital_output_mask`.
    pub configurable_digital_output_mask: u8,
    /// `configurable_digital_output`.
    pub configurable_digital_output: u8,
    /// `tool_digital_output_mask`.
    pub tool_digital_output_mask: u8,
    /// `tool_digital_output`.
    pub tool_digital_output: u8,
    /// `standard_analog_output_mask`.
    pub standard_analog_output_mask: u8,
    /// `standard_analog_output_type`.
    pub standard_analog_output_type: u8,
    /// `standard_analog_output_0`.
    pub standard_analog_output_0: f64,
    /// `standard_analog_output_1`.
    pub standard_analog_output_1: f64,
    /// `external_force_torque`.
    pub external_force_torque: [f64; 6],
    stamps: [Option<WriteStamp>; INPUT_VARIABLE_COUNT],
}

impl Default for InputRegisters {
    fn default() -> Self {
        InputRegisters {
            int_registers: [0; 48],
            double_registers: [0.0; 48],
            bit_registers: 0,
            speed_slider_mask: 0,
            speed_slider_fraction: 0.0,
            standard_digital_output_mask: 0,
            standard_digital_output: 0,
            configurable_digital_output_mask: 0,
            configurable_digital_output: 0,
            tool_digital_output_mask: 0,
            tool_digital_output: 0,
            standard_analog_output_mask: 0,
            standard_analog_output_type: 0,
            standard_analog_output_0: 0.0,
            standard_analog_output_1: 0.0,
            external_force_torque: [0.0; 6],
            stamps: [None; INPUT_VARIABLE_COUNT],
        }
    }
}

impl InputRegisters {
    /// When and by whom `variable` was last written (`None`: never since start).
    pub fn last_write(&self, variable: InputVariable) -> Option<WriteStamp> {
        self.stamps.get(variable.index()).copied().flatten()
    }

    /// Input bit register `n` (0..=127; false beyond).
    pub fn bit(&self, n: u8) -> bool {
        n < 128 && (self.bit_registers >> n) & 1 == 1
    }

    /// The current value of `variable`.
    pub fn value(&self, variable: InputVariable) -> Value {
        let reg = |n: u8| usize::from(n).min(47);
        match variable {
            InputVariable::IntRegister(n) => Value::Int32(self.int_registers[reg(n)]),
            InputVariable::DoubleRegister(n) => Value::Double(self.double_registers[reg(n)]),
            InputVariable::BitRegisters0To31 => Value::Uint32(self.bit_registers as u32),
            InputVariable::BitRegisters32To63 => Value::Uint32((self.bit_registers >> 32) as u32),
            InputVariable::BitRegister(n) => Value::Bool(self.bit(n)),
            InputVariable::SpeedSliderMask => Value::Uint32(self.speed_slider_mask),
            InputVariable::SpeedSliderFraction => Value::Double(self.speed_slider_fraction),
            InputVariable::StandardDigitalOutputMask => Value::Uint8(self.standard_digital_output_mask),
            InputVariable::StandardDigitalOutput => Value::Uint8(self.standard_digital_output),
            InputVariable::ConfigurableDigitalOutputMask => Value::Uint8(self.configurable_digital_output_mask),
            InputVariable::ConfigurableDigitalOutput => Value::Uint8(self.configurable_digital_output),
            InputVariable::ToolDigitalOutputMask => Value::Uint8(self.tool_digital_output_mask),
            InputVariable::ToolDigitalOutput => Value::Uint8(self.tool_digital_output),
            InputVariable::StandardAnalogOutputMask => Value::Uint8(self.standard_analog_output_mask),
            InputVariable::StandardAnalogOutputType => Value::Uint8(self.standard_analog_output_type),
            InputVariable::StandardAnalogOutput0 => Value::Double(self.standard_analog_output_0),
            InputVariable::StandardAnalogOutput1 => Value::Double(self.standard_analog_output_1),
            InputVariable::ExternalForceTorque => Value::Vector6d(self.external_force_torque),
        }
    }

    /// Writes `value` to `variable` and stamps it, as an input data package does; returns
    /// `false` (and changes nothing) when the value's type is not the variable's. The
    /// server calls this; a simulated robot without a server may too.
    pub fn set(&mut self, variable: InputVariable, value: Value, stamp: WriteStamp) -> bool {
        let reg = |n: u8| usize::from(n).min(47);
        match (variable, value) {
            (InputVariable::IntRegister(n), Value::Int32(v)) => self.int_registers[reg(n)] = v,
            (InputVariable::DoubleRegister(n), Value::Double(v)) => self.double_registers[reg(n)] = v,
            (InputVariable::BitRegisters0To31, Value::Uint32(v)) => {
                self.bit_registers = (self.bit_registers & !0xffff_ffff) | u128::from(v)
            }
            (InputVariable::BitRegisters32To63, Value::Uint32(v)) => {
                self.bit_registers = (self.bit_registers & !(0xffff_ffffu128 << 32)) | (u128::from(v) << 32)
            }
            (InputVariable::BitRegister(n), Value::Bool(v)) if n >= FIRST_SINGLE_BIT_REGISTER => {
                let mask = 1u128 << (n & 127);
                if v { self.bit_registers |= mask } else { self.bit_registers &= !mask }
            }
            (InputVariable::SpeedSliderMask, Value::Uint32(v)) => self.speed_slider_mask = v,
            (InputVariable::SpeedSliderFraction, Value::Double(v)) => self.speed_slider_fraction = v,
            (InputVariable::StandardDigitalOutputMask, Value::Uint8(v)) => self.standard_digital_output_mask = v,
            (InputVariable::StandardDigitalOutput, Value::Uint8(v)) => self.standard_digital_output = v,
            (InputVariable::ConfigurableDigitalOutputMask, Value::Uint8(v)) => {
                self.configurable_digital_output_mask = v
            }
            (InputVariable::ConfigurableDigitalOutput, Value::Uint8(v)) => self.configurable_digital_output = v,
            (InputVariable::ToolDigitalOutputMask, Value::Uint8(v)) => self.tool_digital_output_mask = v,
            (InputVariable::ToolDigitalOutput, Value::Uint8(v)) => self.tool_digital_output = v,
            (InputVariable::StandardAnalogOutputMask, Value::Uint8(v)) => self.standard_analog_output_mask = v,
            (InputVariable::StandardAnalogOutputType, Value::Uint8(v)) => self.standard_analog_output_type = v,
            (InputVariable::StandardAnalogOutput0, Value::Double(v)) => self.standard_analog_output_0 = v,
            (InputVariable::StandardAnalogOutput1, Value::Double(v)) => self.standard_analog_output_1 = v,
            (InputVariable::ExternalForceTorque, Value::Vector6d(v)) => self.external_force_torque = v,
            _ => return false,
        }
        if let Some(slot) = self.stamps.get_mut(variable.index()) {
            *slot = Some(stamp);
        }
        true
    }
}

/// Where one streamed output field comes from, resolved once at setup.
#[derive(Debug, Clone, Copy)]
pub(crate) enum OutputSource {
    F64(fn(&OutputSample) -> f64),
    V6(fn(&OutputSample) -> [f64; 6]),
    V3(fn(&OutputSample) -> [f64; 3]),
    I32(fn(&OutputSample) -> i32),
    U32(fn(&OutputSample) -> u32),
    U64(fn(&OutputSample) -> u64),
    V6I32(fn(&OutputSample) -> [i32; 6]),
    OutInt(usize),
    OutDouble(usize),
    OutBitWord(u32),
    OutBit(u8),
    Input(InputVariable),
    Zero(DataType),
}

impl OutputSource {
    /// The source of `variable`.
    pub(crate) fn of(variable: OutputVariable) -> OutputSource {
        use OutputSource as S;
        match variable {
            OutputVariable::IntRegister(n) => S::OutInt(usize::from(n).min(47)),
            OutputVariable::DoubleRegister(n) => S::OutDouble(usize::from(n).min(47)),
            OutputVariable::BitRegister(n) => S::OutBit(n & 127),
            OutputVariable::Input(v) => S::Input(v),
            OutputVariable::Named(_) => match variable.static_name().unwrap_or("") {
                "timestamp" => S::F64(|s| s.timestamp),
                "target_q" => S::V6(|s| s.target_q),
                "target_qd" => S::V6(|s| s.target_qd),
                "target_qdd" => S::V6(|s| s.target_qdd),
                "target_current" => S::V6(|s| s.target_current),
                "target_moment" => S::V6(|s| s.target_moment),
                "actual_q" => S::V6(|s| s.actual_q),
                "actual_qd" => S::V6(|s| s.actual_qd),
                "actual_current" => S::V6(|s| s.actual_current),
                "joint_control_output" => S::V6(|s| s.joint_control_output),
                "actual_TCP_pose" => S::V6(|s| s.actual_tcp_pose),
                "actual_TCP_speed" => S::V6(|s| s.actual_tcp_speed),
                "actual_TCP_force" => S::V6(|s| s.actual_tcp_force),
                "target_TCP_pose" => S::V6(|s| s.target_tcp_pose),
                "target_TCP_speed" => S::V6(|s| s.target_tcp_speed),
                "actual_digital_input_bits" => S::U64(|s| s.actual_digital_input_bits),
                "joint_temperatures" => S::V6(|s| s.joint_temperatures),
                "actual_execution_time" => S::F64(|s| s.actual_execution_time),
                "robot_mode" => S::I32(|s| s.robot_mode),
                "joint_mode" => S::V6I32(|s| s.joint_mode),
                "safety_mode" => S::I32(|s| s.safety_mode),
                "safety_status" => S::I32(|s| s.safety_status),
                "actual_tool_accelerometer" => S::V3(|s| s.actual_tool_accelerometer),
                "speed_scaling" => S::F64(|s| s.speed_scaling),
                "target_speed_fraction" => S::F64(|s| s.target_speed_fraction),
                "actual_momentum" => S::F64(|s| s.actual_momentum),
                "actual_main_voltage" => S::F64(|s| s.actual_main_voltage),
                "actual_robot_voltage" => S::F64(|s| s.actual_robot_voltage),
                "actual_robot_current" => S::F64(|s| s.actual_robot_current),
                "actual_joint_voltage" => S::V6(|s| s.actual_joint_voltage),
                "actual_digital_output_bits" => S::U64(|s| s.actual_digital_output_bits),
                "runtime_state" => S::U32(|s| s.runtime_state),
                "elbow_position" => S::V3(|s| s.elbow_position),
                "elbow_velocity" => S::V3(|s| s.elbow_velocity),
                "robot_status_bits" => S::U32(|s| s.robot_status_bits),
                "safety_status_bits" => S::U32(|s| s.safety_status_bits),
                "output_bit_registers0_to_31" => S::OutBitWord(0),
                "output_bit_registers32_to_63" => S::OutBitWord(32),
                "payload" => S::F64(|s| s.payload),
                "payload_cog" => S::V3(|s| s.payload_cog),
                "payload_inertia" => S::V6(|s| s.payload_inertia),
                "tcp_offset" => S::V6(|s| s.tcp_offset),
                "ft_raw_wrench" => S::V6(|s| s.ft_raw_wrench),
                "script_control_line" => S::U32(|s| s.script_control_line),
                _ => S::Zero(variable.data_type()),
            },
        }
    }

    /// Whether this field reads the input table.
    pub(crate) fn needs_inputs(&self) -> bool {
        matches!(self, OutputSource::Input(_))
    }

    /// Appends this field's bytes.
    pub(crate) fn write(&self, s: &OutputSample, inputs: Option<&InputRegisters>, out: &mut Vec<u8>) {
        fn f64s(v: &[f64], out: &mut Vec<u8>) {
            v.iter().for_each(|x| out.extend_from_slice(&x.to_be_bytes()));
        }
        match self {
            OutputSource::F64(f) => out.extend_from_slice(&f(s).to_be_bytes()),
            OutputSource::V6(f) => f64s(&f(s), out),
            OutputSource::V3(f) => f64s(&f(s), out),
            OutputSource::I32(f) => out.extend_from_slice(&f(s).to_be_bytes()),
            OutputSource::U32(f) => out.extend_from_slice(&f(s).to_be_bytes()),
            OutputSource::U64(f) => out.extend_from_slice(&f(s).to_be_bytes()),
            OutputSource::V6I32(f) => f(s).iter().for_each(|x| out.extend_from_slice(&x.to_be_bytes())),
            OutputSource::OutInt(n) => {
                let v = s.output_int_registers.get(*n).copied().unwrap_or(0);
                out.extend_from_slice(&v.to_be_bytes())
            }
            OutputSource::OutDouble(n) => {
                let v = s.output_double_registers.get(*n).copied().unwrap_or(0.0);
                out.extend_from_slice(&v.to_be_bytes())
            }
            OutputSource::OutBitWord(shift) => {
                let v = (s.output_bit_registers >> shift) as u32;
                out.extend_from_slice(&v.to_be_bytes())
            }
            OutputSource::OutBit(n) => out.push(((s.output_bit_registers >> (n & 127)) & 1) as u8),
            OutputSource::Input(v) => match inputs {
                Some(table) => table.value(*v).encode(out),
                None => v.data_type().zero().encode(out),
            },
            OutputSource::Zero(t) => t.zero().encode(out),
        }
    }
}

/// Numeric codes of the mode variables (RTDE guide; URCL and ur_rtde enums).
pub mod codes {
    /// `robot_mode` −1.
    pub const ROBOT_MODE_NO_CONTROLLER: i32 = -1;
    /// `robot_mode` 0.
    pub const ROBOT_MODE_DISCONNECTED: i32 = 0;
    /// `robot_mode` 1.
    pub const ROBOT_MODE_CONFIRM_SAFETY: i32 = 1;
    /// `robot_mode` 2.
    pub const ROBOT_MODE_BOOTING: i32 = 2;
    /// `robot_mode` 3.
    pub const ROBOT_MODE_POWER_OFF: i32 = 3;
    /// `robot_mode` 4.
    pub const ROBOT_MODE_POWER_ON: i32 = 4;
    /// `robot_mode` 5.
    pub const ROBOT_MODE_IDLE: i32 = 5;
    /// `robot_mode` 6.
    pub const ROBOT_MODE_BACKDRIVE: i32 = 6;
    /// `robot_mode` 7: brakes released, ready to move.
    pub const ROBOT_MODE_RUNNING: i32 = 7;
    /// `robot_mode` 8.
    pub const ROBOT_MODE_UPDATING_FIRMWARE: i32 = 8;
    /// `safety_mode` 1.
    pub const SAFETY_MODE_NORMAL: i32 = 1;
    /// `safety_mode` 2.
    pub const SAFETY_MODE_REDUCED: i32 = 2;
    /// `safety_mode` 3.
    pub const SAFETY_MODE_PROTECTIVE_STOP: i32 = 3;
    /// `safety_mode` 4.
    pub const SAFETY_MODE_RECOVERY: i32 = 4;
    /// `safety_mode` 5.
    pub const SAFETY_MODE_SAFEGUARD_STOP: i32 = 5;
    /// `safety_mode` 6.
    pub const SAFETY_MODE_SYSTEM_EMERGENCY_STOP: i32 = 6;
    /// `safety_mode` 7.
    pub const SAFETY_MODE_ROBOT_EMERGENCY_STOP: i32 = 7;
    /// `safety_mode` 8.
    pub const SAFETY_MODE_VIOLATION: i32 = 8;
    /// `safety_mode` 9.
    pub const SAFETY_MODE_FAULT: i32 = 9;
    /// `runtime_state` 0.
    pub const RUNTIME_STATE_STOPPING: u32 = 0;
    /// `runtime_state` 1.
    pub const RUNTIME_STATE_STOPPED: u32 = 1;
    /// `runtime_state` 2: a program is running.
    pub const RUNTIME_STATE_PLAYING: u32 = 2;
    /// `runtime_state` 3.
    pub const RUNTIME_STATE_PAUSING: u32 = 3;
    /// `runtime_state` 4.
    pub const RUNTIME_STATE_PAUSED: u32 = 4;
    /// `runtime_state` 5.
    pub const RUNTIME_STATE_RESUMING: u32 = 5;
    /// `robot_status_bits` bit 0: power on.
    pub const ROBOT_STATUS_POWER_ON: u32 = 1 << 0;
    /// `robot_status_bits` bit 1: program running.
    pub const ROBOT_STATUS_PROGRAM_RUNNING: u32 = 1 << 1;
    /// `robot_status_bits` bit 2: teach button pressed.
    pub const ROBOT_STATUS_TEACH_BUTTON: u32 = 1 << 2;
    /// `robot_status_bits` bit 3: power button pressed.
    pub const ROBOT_STATUS_POWER_BUTTON: u32 = 1 << 3;
    /// `safety_status_bits` bit 0: normal mode.
    pub const SAFETY_STATUS_NORMAL: u32 = 1 << 0;
    /// `safety_status_bits` bit 1: reduced mode.
    pub const SAFETY_STATUS_REDUCED: u32 = 1 << 1;
    /// `safety_status_bits` bit 2: protective stopped.
    pub const SAFETY_STATUS_PROTECTIVE_STOPPED: u32 = 1 << 2;
    /// `safety_status_bits` bit 3: recovery mode.
    pub const SAFETY_STATUS_RECOVERY: u32 = 1 << 3;
    /// `safety_status_bits` bit 4: safeguard stopped.
    pub const SAFETY_STATUS_SAFEGUARD_STOPPED: u32 = 1 << 4;
    /// `safety_status_bits` bit 5: system emergency stopped.
    pub const SAFETY_STATUS_SYSTEM_EMERGENCY_STOPPED: u32 = 1 << 5;
    /// `safety_status_bits` bit 6: robot emergency stopped.
    pub const SAFETY_STATUS_ROBOT_EMERGENCY_STOPPED: u32 = 1 << 6;
    /// `safety_status_bits` bit 7: emergency stopped.
    pub const SAFETY_STATUS_EMERGENCY_STOPPED: u32 = 1 << 7;
    /// `safety_status_bits` bit 8: violation.
    pub const SAFETY_STATUS_VIOLATION: u32 = 1 << 8;
    /// `safety_status_bits` bit 9: fault.
    pub const SAFETY_STATUS_FAULT: u32 = 1 << 9;
    /// `safety_status_bits` bit 10: stopped due to safety.
    pub const SAFETY_STATUS_STOPPED_DUE_TO_SAFETY: u32 = 1 << 10;
}
