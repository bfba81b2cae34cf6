//! CiA 402 (IEC 61800-7-201) drive profile: the power state machine as seen from both ends.
//!
//! LOLA's ELMO Gold drives are CiA 402 servo drives on EtherCAT (thesis section 3.2.2) run in
//! cyclic synchronous position mode (CSP, mode 8): the MainDevice sends a new target position
//! every bus cycle and the drive closes its position loop on it. This module holds the
//! statusword decoding and controlword encoding the bus block uses, and the device-side
//! transition function the simulated drive of the virtual segment uses, so both sides agree.
//!
//! Statusword masks: `&0x4F = 0x00` not ready to switch on, `&0x4F = 0x40` switch-on
//! disabled, `&0x6F = 0x21` ready to switch on, `&0x6F = 0x23` switched on, `&0x6F = 0x27`
//! operation enabled, `&0x6F = 0x07` quick stop active, `&0x4F = 0x0F` fault reaction active,
//! `&0x4F = 0x08` fault. Controlword commands: shutdown 0x06, switch on 0x07, enable operation
//! 0x0F, disable voltage 0x00, quick stop 0x02, fault reset: rising edge of bit 7 (0x80).

use serde::{Deserialize, Serialize};

/// Object indices used by the bus block and the simulated drive.
pub mod obj {
    pub const CONTROLWORD: u16 = 0x6040;
    pub const STATUSWORD: u16 = 0x6041;
    pub const QUICK_STOP_OPTION: u16 = 0x605A;
    pub const MODES_OF_OPERATION: u16 = 0x6060;
    pub const MODES_DISPLAY: u16 = 0x6061;
    pub const POSITION_ACTUAL: u16 = 0x6064;
    pub const FOLLOWING_ERROR_WINDOW: u16 = 0x6065;
    pub const VELOCITY_ACTUAL: u16 = 0x606C;
    pub const CURRENT_ACTUAL: u16 = 0x6078;
    pub const TARGET_POSITION: u16 = 0x607A;
    pub const VELOCITY_OFFSET: u16 = 0x60B1;
    pub const TORQUE_OFFSET: u16 = 0x60B2;
    pub const INTERPOLATION_PERIOD: u16 = 0x60C2;
    pub const ERROR_CODE: u16 = 0x603F;
    pub const RXPDO_ASSIGN: u16 = 0x1C12;
    pub const TXPDO_ASSIGN: u16 = 0x1C13;
    pub const RXPDO_MAP: u16 = 0x1600;
    pub const TXPDO_MAP: u16 = 0x1A00;
    /// Sync manager 2 (outputs) / 3 (inputs) parameters (ETG.1020): sub 1 synchronization
    /// type (u16), 2 cycle time (u32, ns), 3 shift time (u32, ns), 4 synchronization types
    /// supported (u16), 5 minimum cycle time (u32, ns).
    pub const SM_OUTPUT_PARAMS: u16 = 0x1C32;
    pub const SM_INPUT_PARAMS: u16 = 0x1C33;
}

/// Synchronization types of 0x1C32/0x1C33 sub 1 (ETG.1020).
pub mod sync_type {
    pub const FREE_RUN: u16 = 0x00;
    /// Synchronous with the SM2 (outputs) event.
    pub const SM: u16 = 0x01;
    /// DC mode, synchronous with SYNC0.
    pub const DC_SYNC0: u16 = 0x02;
    /// 0x1C33 only: inputs latched with the SM2 event.
    pub const SM2_EVENT: u16 = 0x22;
}

/// Cyclic synchronous position mode (0x6060 value).
pub const MODE_CSP: i8 = 8;

/// Controlword commands.
pub mod cw {
    pub const DISABLE_VOLTAGE: u16 = 0x0000;
    pub const QUICK_STOP: u16 = 0x0002;
    pub const SHUTDOWN: u16 = 0x0006;
    pub const SWITCH_ON: u16 = 0x0007;
    pub const ENABLE_OPERATION: u16 = 0x000F;
    pub const FAULT_RESET: u16 = 0x0080;
}

/// The eight states of the CiA 402 power state machine.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[repr(u8)]
pub enum DriveState {
    #[default]
    NotReadyToSwitchOn = 0,
    SwitchOnDisabled = 1,
    ReadyToSwitchOn = 2,
    SwitchedOn = 3,
    OperationEnabled = 4,
    QuickStopActive = 5,
    FaultReactionActive = 6,
    Fault = 7,
}

impl DriveState {
    /// Decodes a statusword (masks in the module doc).
    pub fn from_statusword(sw: u16) -> DriveState {
        if sw & 0x4F == 0x08 {
            DriveState::Fault
        } else if sw & 0x4F == 0x0F {
            DriveState::FaultReactionActive
        } else if sw & 0x4F == 0x40 {
            DriveState::SwitchOnDisabled
        } else if sw & 0x6F == 0x27 {
            DriveState::OperationEnabled
        } else if sw & 0x6F == 0x23 {
            DriveState::SwitchedOn
        } else if sw & 0x6F == 0x21 {
            DriveState::ReadyToSwitchOn
        } else if sw & 0x6F == 0x07 {
            DriveState::QuickStopActive
        } else {
            DriveState::NotReadyToSwitchOn
        }
    }

    /// The state bits of the statusword (bits 0–3, 5, 6) plus "voltage enabled" (bit 4) where
    /// the power stage is on.
    pub fn statusword_bits(self) -> u16 {
        match self {
            DriveState::NotReadyToSwitchOn => 0x0000,
            DriveState::SwitchOnDisabled => 0x0040,
            DriveState::ReadyToSwitchOn => 0x0031,
            DriveState::SwitchedOn => 0x0033,
            DriveState::OperationEnabled => 0x0037,
            DriveState::QuickStopActive => 0x0017,
            DriveState::FaultReactionActive => 0x001F,
            DriveState::Fault => 0x0008,
        }
    }

    /// The code published on the bus block's `drive_state` port.
    pub fn code(self) -> u8 {
        self as u8
    }

    pub fn name(self) -> &'static str {
        match self {
            DriveState::NotReadyToSwitchOn => "not ready to switch on",
            DriveState::SwitchOnDisabled => "switch on disabled",
            DriveState::ReadyToSwitchOn => "ready to switch on",
            DriveState::SwitchedOn => "switched on",
            DriveState::OperationEnabled => "operation enabled",
            DriveState::QuickStopActive => "quick stop active",
            DriveState::FaultReactionActive => "fault reaction active",
            DriveState::Fault => "fault",
        }
    }

    /// Device side: the state after the drive saw controlword `cw` (`prev_cw` is the previous
    /// one, for the fault-reset edge). Transition numbers as in IEC 61800-7-201.
    pub fn device_transition(self, cw: u16, prev_cw: u16) -> DriveState {
        use DriveState::*;
        let shutdown = cw & 0x87 == 0x06;
        let switch_on = cw & 0x8F == 0x07;
        let enable = cw & 0x8F == 0x0F;
        let disable_voltage = cw & 0x82 == 0x00;
        let quick_stop = cw & 0x86 == 0x02;
        let fault_reset_edge = cw & 0x80 != 0 && prev_cw & 0x80 == 0;
        match self {
            NotReadyToSwitchOn => SwitchOnDisabled,          // 1: automatic after self test
            SwitchOnDisabled if shutdown => ReadyToSwitchOn, // 2
            SwitchOnDisabled => SwitchOnDisabled,
            ReadyToSwitchOn if switch_on || enable => SwitchedOn,                 // 3
            ReadyToSwitchOn if disable_voltage || quick_stop => SwitchOnDisabled, // 7
            ReadyToSwitchOn => ReadyToSwitchOn,
            SwitchedOn if enable => OperationEnabled,                        // 4
            SwitchedOn if shutdown => ReadyToSwitchOn,                       // 6
            SwitchedOn if disable_voltage || quick_stop => SwitchOnDisabled, // 10
            SwitchedOn => SwitchedOn,
            OperationEnabled if quick_stop => QuickStopActive,       // 11
            OperationEnabled if disable_voltage => SwitchOnDisabled, // 9
            OperationEnabled if shutdown => ReadyToSwitchOn,         // 8
            OperationEnabled if switch_on => SwitchedOn,             // 5
            OperationEnabled => OperationEnabled,
            QuickStopActive if disable_voltage => SwitchOnDisabled, // 12
            QuickStopActive => QuickStopActive,
            FaultReactionActive => Fault,                  // 14: reaction done
            Fault if fault_reset_edge => SwitchOnDisabled, // 15
            Fault => Fault,
        }
    }
}

/// MainDevice side: what to write to the controlword next, given the decoded state.
///
/// - `enable`: bring the drive to (and keep it in) operation enabled;
/// - `quick_stop`: command quick stop (a drive in operation enabled goes to quick stop
///   active and stays there; one that is not enabled is switched off);
/// - `reset`: a reset was requested: leave quick stop (disable voltage) and acknowledge a
///   fault with a rising edge of bit 7 (`prev_cw` is what was sent last cycle).
pub fn next_controlword(state: DriveState, enable: bool, quick_stop: bool, reset: bool, prev_cw: u16) -> u16 {
    use DriveState::*;
    if quick_stop {
        return match state {
            OperationEnabled | QuickStopActive => cw::QUICK_STOP,
            _ => cw::DISABLE_VOLTAGE,
        };
    }
    match state {
        Fault if reset => {
            if prev_cw & cw::FAULT_RESET != 0 {
                cw::DISABLE_VOLTAGE // edge done: take bit 7 back down for the next edge
            } else {
                cw::FAULT_RESET
            }
        }
        Fault | FaultReactionActive => cw::DISABLE_VOLTAGE,
        QuickStopActive if reset => cw::DISABLE_VOLTAGE,
        QuickStopActive => cw::QUICK_STOP,
        _ if !enable => cw::SHUTDOWN,
        NotReadyToSwitchOn | SwitchOnDisabled => cw::SHUTDOWN,
        ReadyToSwitchOn => cw::SWITCH_ON,
        SwitchedOn | OperationEnabled => cw::ENABLE_OPERATION,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn statusword_round_trip_and_masks() {
        for s in [
            DriveState::NotReadyToSwitchOn,
            DriveState::SwitchOnDisabled,
            DriveState::ReadyToSwitchOn,
            DriveState::SwitchedOn,
            DriveState::OperationEnabled,
            DriveState::QuickStopActive,
            DriveState::FaultReactionActive,
            DriveState::Fault,
        ] {
            // With the remote bit and target reached set, as a real drive reports them.
            assert_eq!(DriveState::from_statusword(s.statusword_bits() | 0x0600), s, "{s:?}");
        }
    }

    #[test]
    fn master_sequence_reaches_operation_enabled() {
        let mut s = DriveState::NotReadyToSwitchOn;
        let mut prev = 0;
        let mut seen = vec![];
        for _ in 0..6 {
            let c = next_controlword(s, true, false, false, prev);
            s = s.device_transition(c, prev);
            prev = c;
            seen.push(c);
        }
        println!("controlwords {seen:04x?} -> {s:?}");
        assert_eq!(s, DriveState::OperationEnabled);
        // Fault, then reset needs an edge.
        s = DriveState::Fault;
        let c1 = next_controlword(s, true, false, true, 0);
        assert_eq!(c1, cw::FAULT_RESET);
        assert_eq!(s.device_transition(c1, 0), DriveState::SwitchOnDisabled);
        assert_eq!(s.device_transition(c1, c1), DriveState::Fault, "no edge, no reset");
    }
}
