//! The ethercrab MainDevice against the virtual segment: discovery, CoE PDO configuration,
//! OP, and cyclic exchange with CiA 402 drives (through the real ethercrab stack).

use gaitflow_hw::ethercat::cia402::{DriveState, next_controlword};
use gaitflow_hw::ethercat::{BusMaster, BusOptions, CycleOutcome, DriveInputs, DriveOutputs, Link, SegmentParams, VirtualSegment};

fn open(n: usize) -> (BusMaster, gaitflow_hw::ethercat::SharedSegment) {
    let seg = VirtualSegment::new(&SegmentParams { drives: n, ..SegmentParams::default() }).shared();
    let bus = BusMaster::open(Link::Virtual(seg.clone()), &BusOptions { drives: n, ..BusOptions::default() }).unwrap();
    (bus, seg)
}

#[test]
fn drives_reach_op_with_the_csp_mapping_and_enable() {
    let n = 4;
    let (mut bus, seg) = open(n);
    {
        let s = seg.lock();
        for i in 0..n {
            let st = s.esc_stats(i).unwrap();
            println!("drive {i}: AL {:#04x}, {:?}, name {:?}", s.al_state(i).unwrap(), st, bus.names[i]);
            assert_eq!(s.al_state(i), Some(0x08), "drive {i} in OP");
            assert!(st.sdo_requests >= 20, "PDO mapping written and read over CoE");
            assert_eq!(st.sdo_aborts, 0);
        }
    }
    let mut out = vec![DriveOutputs::default(); n];
    let mut inp = vec![DriveInputs::default(); n];
    let mut op = vec![false; n];
    for _ in 0..10 {
        for i in 0..n {
            let st = DriveState::from_statusword(inp[i].statusword);
            out[i].controlword = next_controlword(st, true, false, false, out[i].controlword);
            out[i].target_position = inp[i].position_actual;
        }
        let r = bus.cycle(&out, &mut inp, &mut op);
        assert_eq!(r, CycleOutcome::Ok);
    }
    for i in 0..n {
        println!("drive {i}: statusword {:#06x} mode {}", inp[i].statusword, inp[i].mode_display);
        assert_eq!(DriveState::from_statusword(inp[i].statusword), DriveState::OperationEnabled);
        assert_eq!(inp[i].mode_display, 8, "CSP");
        assert!(op[i]);
    }
}
