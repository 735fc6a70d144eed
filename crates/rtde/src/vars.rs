//! The controller's variable table: which names exist in which direction and their types.
//!
//! The table follows the RTDE guide's output and input lists as implemented by UR's client
//! library (`g_type_list`). Registers are spelled exactly as the controller spells them:
//! `input_int_register_0` … `_47`, `input_bit_registers0_to_31`, `input_bit_register_64`
//! … `_127` (single bits below 64 are only reachable through the two 32-bit words).
//! Registers 0..=23 are reserved for the fieldbus/PLC interfaces, 24..=47 for external
//! RTDE clients such as this project's bridge.

use crate::types::DataType;

/// Number of integer and of double registers in each direction.
pub const REGISTER_COUNT: u8 = 48;
/// First register reserved for external RTDE clients (0..=23 are the fieldbus's).
pub const FIRST_EXTERNAL_REGISTER: u8 = 24;
/// First bit register addressable as a single `BOOL` (lower bits come in two words).
pub const FIRST_SINGLE_BIT_REGISTER: u8 = 64;
/// Number of bit registers in each direction (0..=127).
pub const BIT_REGISTER_COUNT: u8 = 128;

/// Output variables that are not registers, with their types.
const OUTPUTS: &[(&str, DataType)] = &[
    ("timestamp", DataType::Double),
    ("target_q", DataType::Vector6d),
    ("target_qd", DataType::Vector6d),
    ("target_qdd", DataType::Vector6d),
    ("target_current", DataType::Vector6d),
    ("target_moment", DataType::Vector6d),
    ("actual_q", DataType::Vector6d),
    ("actual_qd", DataType::Vector6d),
    ("actual_current", DataType::Vector6d),
    ("actual_current_window", DataType::Vector6d),
    ("joint_control_output", DataType::Vector6d),
    ("actual_TCP_pose", DataType::Vector6d),
    ("actual_TCP_speed", DataType::Vector6d),
    ("actual_TCP_force", DataType::Vector6d),
    ("target_TCP_pose", DataType::Vector6d),
    ("target_TCP_speed", DataType::Vector6d),
    ("actual_digital_input_bits", DataType::Uint64),
    ("joint_temperatures", DataType::Vector6d),
    ("actual_execution_time", DataType::Double),
    ("robot_mode", DataType::Int32),
    ("joint_mode", DataType::Vector6Int32),
    ("safety_mode", DataType::Int32),
    ("safety_status", DataType::Int32),
    ("actual_tool_accelerometer", DataType::Vector3d),
    ("speed_scaling", DataType::Double),
    ("target_speed_fraction", DataType::Double),
    ("actual_momentum", DataType::Double),
    ("actual_main_voltage", DataType::Double),
    ("actual_robot_voltage", DataType::Double),
    ("actual_robot_current", DataType::Double),
    ("actual_joint_voltage", DataType::Vector6d),
    ("actual_digital_output_bits", DataType::Uint64),
    ("runtime_state", DataType::Uint32),
    ("elbow_position", DataType::Vector3d),
    ("elbow_velocity", DataType::Vector3d),
    ("robot_status_bits", DataType::Uint32),
    ("safety_status_bits", DataType::Uint32),
    ("analog_io_types", DataType::Uint32),
    ("standard_analog_input0", DataType::Double),
    ("standard_analog_input1", DataType::Double),
    ("standard_analog_output0", DataType::Double),
    ("standard_analog_output1", DataType::Double),
    ("io_current", DataType::Double),
    ("euromap67_input_bits", DataType::Uint32),
    ("euromap67_output_bits", DataType::Uint32),
    ("euromap67_24V_voltage", DataType::Double),
    ("euromap67_24V_current", DataType::Double),
    ("tool_mode", DataType::Uint32),
    ("tool_analog_input_types", DataType::Uint32),
    ("tool_analog_input0", DataType::Double),
    ("tool_analog_input1", DataType::Double),
    ("tool_output_voltage", DataType::Int32),
    ("tool_output_current", DataType::Double),
    ("tool_temperature", DataType::Double),
    ("tcp_force_scalar", DataType::Double),
    ("output_bit_registers0_to_31", DataType::Uint32),
    ("output_bit_registers32_to_63", DataType::Uint32),
    ("tool_output_mode", DataType::Uint8),
    ("tool_digital_output0_mode", DataType::Uint8),
    ("tool_digital_output1_mode", DataType::Uint8),
    ("payload", DataType::Double),
    ("payload_cog", DataType::Vector3d),
    ("payload_inertia", DataType::Vector6d),
    ("script_control_line", DataType::Uint32),
    ("ft_raw_wrench", DataType::Vector6d),
    ("joint_position_deviation_ratio", DataType::Double),
    ("collision_detection_ratio", DataType::Double),
    ("time_scale_source", DataType::Int32),
    ("tcp_offset", DataType::Vector6d),
];

/// An output (controller → client) variable the server can stream, resolved from its name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum OutputVariable {
    /// A non-register variable from the table, by index into it.
    Named(u8),
    /// `output_int_register_N`.
    IntRegister(u8),
    /// `output_double_register_N`.
    DoubleRegister(u8),
    /// `output_bit_registers0_to_31`-style words are named; single bits 64..=127 here.
    BitRegister(u8),
    /// An input variable read back as an output (the controller allows this for the
    /// registers: `input_int_register_N`, `input_double_register_N`, bit words, bits).
    Input(InputVariable),
}

impl OutputVariable {
    /// Resolves a controller output name; `None` when the controller has no such output.
    pub fn from_name(name: &str) -> Option<OutputVariable> {
        if let Some(i) = OUTPUTS.iter().position(|(n, _)| *n == name) {
            return u8::try_from(i).ok().map(OutputVariable::Named);
        }
        if let Some(n) = register_index(name, "output_int_register_", 0, REGISTER_COUNT) {
            return Some(OutputVariable::IntRegister(n));
        }
        if let Some(n) = register_index(name, "output_double_register_", 0, REGISTER_COUNT) {
            return Some(OutputVariable::DoubleRegister(n));
        }
        if let Some(n) = register_index(name, "output_bit_register_", FIRST_SINGLE_BIT_REGISTER, BIT_REGISTER_COUNT) {
            return Some(OutputVariable::BitRegister(n));
        }
        match InputVariable::from_name(name)? {
            v @ (InputVariable::IntRegister(_)
            | InputVariable::DoubleRegister(_)
            | InputVariable::BitRegisters0To31
            | InputVariable::BitRegisters32To63
            | InputVariable::BitRegister(_)) => Some(OutputVariable::Input(v)),
            _ => None,
        }
    }

    /// The controller's name of this output.
    pub fn name(&self) -> String {
        match self {
            OutputVariable::Named(i) => OUTPUTS.get(usize::from(*i)).map(|(n, _)| (*n).to_owned()).unwrap_or_default(),
            OutputVariable::IntRegister(n) => format!("output_int_register_{n}"),
            OutputVariable::DoubleRegister(n) => format!("output_double_register_{n}"),
            OutputVariable::BitRegister(n) => format!("output_bit_register_{n}"),
            OutputVariable::Input(v) => v.name(),
        }
    }

    /// The wire type.
    pub fn data_type(&self) -> DataType {
        match self {
            OutputVariable::Named(i) => OUTPUTS.get(usize::from(*i)).map(|(_, t)| *t).unwrap_or(DataType::Double),
            OutputVariable::IntRegister(_) => DataType::Int32,
            OutputVariable::DoubleRegister(_) => DataType::Double,
            OutputVariable::BitRegister(_) => DataType::Bool,
            OutputVariable::Input(v) => v.data_type(),
        }
    }

    /// For a table variable, its name as a `&'static str` (used for dispatch).
    pub(crate) fn static_name(&self) -> Option<&'static str> {
        match self {
            OutputVariable::Named(i) => OUTPUTS.get(usize::from(*i)).map(|(n, _)| *n),
            _ => None,
        }
    }
}

/// An input (client → controller) variable, resolved from its name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum InputVariable {
    /// `input_int_register_N`, N in 0..=47 (`INT32`).
    IntRegister(u8),
    /// `input_double_register_N`, N in 0..=47 (`DOUBLE`).
    DoubleRegister(u8),
    /// `input_bit_registers0_to_31` (`UINT32`, bit i = register i).
    BitRegisters0To31,
    /// `input_bit_registers32_to_63` (`UINT32`, bit i = register 32 + i).
    BitRegisters32To63,
    /// `input_bit_register_N`, N in 64..=127 (`BOOL`).
    BitRegister(u8),
    /// `speed_slider_mask` (`UINT32`; 1 = apply `speed_slider_fraction`).
    SpeedSliderMask,
    /// `speed_slider_fraction` (`DOUBLE`, 0..=1).
    SpeedSliderFraction,
    /// `standard_digital_output_mask` (`UINT8`).
    StandardDigitalOutputMask,
    /// `standard_digital_output` (`UINT8`).
    StandardDigitalOutput,
    /// `configurable_digital_output_mask` (`UINT8`).
    ConfigurableDigitalOutputMask,
    /// `configurable_digital_output` (`UINT8`).
    ConfigurableDigitalOutput,
    /// `tool_digital_output_mask` (`UINT8`).
    ToolDigitalOutputMask,
    /// `tool_digital_output` (`UINT8`).
    ToolDigitalOutput,
    /// `standard_analog_output_mask` (`UINT8`).
    StandardAnalogOutputMask,
    /// `standard_analog_output_type` (`UINT8`).
    StandardAnalogOutputType,
    /// `standard_analog_output_0` (`DOUBLE`).
    StandardAnalogOutput0,
    /// `standard_analog_output_1` (`DOUBLE`).
    StandardAnalogOutput1,
    /// `external_force_torque` (`VECTOR6D`).
    ExternalForceTorque,
}

/// Input variables that are not registers: name, variant, type.
const NAMED_INPUTS: &[(&str, InputVariable, DataType)] = &[
    ("input_bit_registers0_to_31", InputVariable::BitRegisters0To31, DataType::Uint32),
    ("input_bit_registers32_to_63", InputVariable::BitRegisters32To63, DataType::Uint32),
    ("speed_slider_mask", InputVariable::SpeedSliderMask, DataType::Uint32),
    ("speed_slider_fraction", InputVariable::SpeedSliderFraction, DataType::Double),
    ("standard_digital_output_mask", InputVariable::StandardDigitalOutputMask, DataType::Uint8),
    ("standard_digital_output", InputVariable::StandardDigitalOutput, DataType::Uint8),
    ("configurable_digital_output_mask", InputVariable::ConfigurableDigitalOutputMask, DataType::Uint8),
    ("configurable_digital_output", InputVariable::ConfigurableDigitalOutput, DataType::Uint8),
    ("tool_digital_output_mask", InputVariable::ToolDigitalOutputMask, DataType::Uint8),
    ("tool_digital_output", InputVariable::ToolDigitalOutput, DataType::Uint8),
    ("standard_analog_output_mask", InputVariable::StandardAnalogOutputMask, DataType::Uint8),
    ("standard_analog_output_type", InputVariable::StandardAnalogOutputType, DataType::Uint8),
    ("standard_analog_output_0", InputVariable::StandardAnalogOutput0, DataType::Double),
    ("standard_analog_output_1", InputVariable::StandardAnalogOutput1, DataType::Double),
    ("external_force_torque", InputVariable::ExternalForceTorque, DataType::Vector6d),
];

/// Number of distinct input variables ([`InputVariable::index`] is below this).
pub const INPUT_VARIABLE_COUNT: usize = 48 + 48 + 64 + NAMED_INPUT_COUNT;
const NAMED_INPUT_COUNT: usize = 15;

impl InputVariable {
    /// Resolves a controller input name; `None` when the controller has no such input.
    pub fn from_name(name: &str) -> Option<InputVariable> {
        if let Some((_, v, _)) = NAMED_INPUTS.iter().find(|(n, _, _)| *n == name) {
            return Some(*v);
        }
        if let Some(n) = register_index(name, "input_int_register_", 0, REGISTER_COUNT) {
            return Some(InputVariable::IntRegister(n));
        }
        if let Some(n) = register_index(name, "input_double_register_", 0, REGISTER_COUNT) {
            return Some(InputVariable::DoubleRegister(n));
        }
        register_index(name, "input_bit_register_", FIRST_SINGLE_BIT_REGISTER, BIT_REGISTER_COUNT)
            .map(InputVariable::BitRegister)
    }

    /// The controller's name of this input.
    pub fn name(&self) -> String {
        match self {
            InputVariable::IntRegister(n) => format!("input_int_register_{n}"),
            InputVariable::DoubleRegister(n) => format!("input_double_register_{n}"),
            InputVariable::BitRegister(n) => format!("input_bit_register_{n}"),
            other => {
                NAMED_INPUTS.iter().find(|(_, v, _)| v == other).map(|(n, _, _)| (*n).to_owned()).unwrap_or_default()
            }
        }
    }

    /// The wire type.
    pub fn data_type(&self) -> DataType {
        match self {
            InputVariable::IntRegister(_) => DataType::Int32,
            InputVariable::DoubleRegister(_) => DataType::Double,
            InputVariable::BitRegister(_) => DataType::Bool,
            other => NAMED_INPUTS.iter().find(|(_, v, _)| v == other).map(|(_, _, t)| *t).unwrap_or(DataType::Double),
        }
    }

    /// A dense index in `0..INPUT_VARIABLE_COUNT` (for per-variable tables).
    pub fn index(&self) -> usize {
        match self {
            InputVariable::IntRegister(n) => usize::from(*n).min(47),
            InputVariable::DoubleRegister(n) => 48 + usize::from(*n).min(47),
            InputVariable::BitRegister(n) => 96 + usize::from(n.saturating_sub(FIRST_SINGLE_BIT_REGISTER)).min(63),
            other => 160 + NAMED_INPUTS.iter().position(|(_, v, _)| v == other).unwrap_or(0),
        }
    }

    /// Every input variable, in [`index`](Self::index) order.
    pub fn all() -> impl Iterator<Item = InputVariable> {
        (0..REGISTER_COUNT)
            .map(InputVariable::IntRegister)
            .chain((0..REGISTER_COUNT).map(InputVariable::DoubleRegister))
            .chain((FIRST_SINGLE_BIT_REGISTER..BIT_REGISTER_COUNT).map(InputVariable::BitRegister))
            .chain(NAMED_INPUTS.iter().map(|(_, v, _)| *v))
    }
}

/// The type of an output variable, if the controller has it.
pub fn output_type(name: &str) -> Option<DataType> {
    OutputVariable::from_name(name).map(|v| v.data_type())
}

/// The type of an input variable, if the controller has it.
pub fn input_type(name: &str) -> Option<DataType> {
    InputVariable::from_name(name).map(|v| v.data_type())
}

/// Parses `prefix` + canonical decimal N with `lo <= N < hi` (no sign, no leading zeros).
fn register_index(name: &str, prefix: &str, lo: u8, hi: u8) -> Option<u8> {
    let digits = name.strip_prefix(prefix)?;
    if digits.is_empty()
        || digits.len() > 3
        || !digits.bytes().all(|b| b.is_ascii_digit())
        || (digits.len() > 1 && digits.starts_with('0'))
    {
        return None;
    }
    let n: u8 = digits.parse().ok()?;
    (lo..hi).contains(&n).then_some(n)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reference_variables_have_the_reference_types() {
        let outputs = [
            ("timestamp", DataType::Double),
            ("actual_q", DataType::Vector6d),
            ("actual_qd", DataType::Vector6d),
            ("actual_TCP_pose", DataType::Vector6d),
            ("actual_TCP_speed", DataType::Vector6d),
            ("target_q", DataType::Vector6d),
            ("target_qd", DataType::Vector6d),
            ("target_qdd", DataType::Vector6d),
            ("target_TCP_pose", DataType::Vector6d),
            ("robot_mode", DataType::Int32),
            ("safety_mode", DataType::Int32),
            ("safety_status", DataType::Int32),
            ("runtime_state", DataType::Uint32),
            ("robot_status_bits", DataType::Uint32),
            ("safety_status_bits", DataType::Uint32),
            ("speed_scaling", DataType::Double),
            ("target_speed_fraction", DataType::Double),
            ("output_int_register_0", DataType::Int32),
            ("output_int_register_47", DataType::Int32),
            ("output_double_register_24", DataType::Double),
            ("input_int_register_24", DataType::Int32),
            ("input_bit_registers0_to_31", DataType::Uint32),
        ];
        for (name, ty) in outputs {
            assert_eq!(output_type(name), Some(ty), "{name}");
            assert_eq!(OutputVariable::from_name(name).map(|v| v.name()).as_deref(), Some(name));
        }
        let inputs = [
            ("input_int_register_0", DataType::Int32),
            ("input_int_register_47", DataType::Int32),
            ("input_double_register_29", DataType::Double),
            ("input_bit_registers0_to_31", DataType::Uint32),
            ("input_bit_registers32_to_63", DataType::Uint32),
            ("input_bit_register_64", DataType::Bool),
            ("input_bit_register_127", DataType::Bool),
            ("speed_slider_mask", DataType::Uint32),
            ("speed_slider_fraction", DataType::Double),
            ("external_force_torque", DataType::Vector6d),
        ];
        for (name, ty) in inputs {
            assert_eq!(input_type(name), Some(ty), "{name}");
            assert_eq!(InputVariable::from_name(name).map(|v| v.name()).as_deref(), Some(name));
        }
    }

    #[test]
    fn out_of_range_and_non_canonical_names_do_not_exist() {
        for name in [
            "output_int_register_48",
            "output_int_register_07",
            "output_int_register_",
            "output_int_register_+1",
            "input_bit_register_63",
            "input_bit_register_128",
            "actual_tcp_pose",
            "timestamp ",
            "",
        ] {
            assert_eq!(output_type(name), None, "{name}");
            assert_eq!(input_type(name), None, "{name}");
        }
        assert_eq!(input_type("actual_q"), None);
        assert_eq!(output_type("speed_slider_mask"), None);
    }

    #[test]
    fn input_indices_are_dense_and_distinct() {
        let all: Vec<InputVariable> = InputVariable::all().collect();
        assert_eq!(all.len(), INPUT_VARIABLE_COUNT);
        assert_eq!(NAMED_INPUTS.len(), NAMED_INPUT_COUNT);
        for (i, v) in all.iter().enumerate() {
            assert_eq!(v.index(), i, "{v:?}");
            assert_eq!(InputVariable::from_name(&v.name()), Some(*v));
        }
    }
}
