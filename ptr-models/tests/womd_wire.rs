//! Protobuf wire details with hand-crafted bytes (reference section 5, "Wire types"): packed AND
//! unpacked repeated scalars, unknown fields (skipped), any field order, negative int32 as a 10-byte
//! varint, an empty oneof, and both encodings of a oneof member.

use ptr_models::scenario::proto::{decode_scenario, encode_scenario, PScenario};
use ptr_models::scenario::*;

fn varint(mut v: u64, out: &mut Vec<u8>) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

fn key(field: u32, wt: u8, out: &mut Vec<u8>) {
    varint(((field as u64) << 3) | wt as u64, out);
}

fn f64_field(field: u32, v: f64, out: &mut Vec<u8>) {
    key(field, 1, out);
    out.extend_from_slice(&v.to_le_bytes());
}

fn f32_field(field: u32, v: f32, out: &mut Vec<u8>) {
    key(field, 5, out);
    out.extend_from_slice(&v.to_le_bytes());
}

fn int_field(field: u32, v: i64, out: &mut Vec<u8>) {
    key(field, 0, out);
    varint(v as u64, out);
}

fn bytes_field(field: u32, b: &[u8], out: &mut Vec<u8>) {
    key(field, 2, out);
    varint(b.len() as u64, out);
    out.extend_from_slice(b);
}

fn decode(b: &[u8]) -> Scenario {
    decode_scenario(b).unwrap_or_else(|e| panic!("{e:?}"))
}

#[test]
fn timestamps_packed_and_unpacked_agree() {
    let ts = [0.0, 0.1, 0.2];
    let mut unpacked = Vec::new();
    for t in ts {
        f64_field(1, t, &mut unpacked);
    }
    let mut payload = Vec::new();
    for t in ts {
        payload.extend_from_slice(f64::to_le_bytes(t).as_slice());
    }
    let mut packed = Vec::new();
    bytes_field(1, &payload, &mut packed);
    assert_eq!(decode(&unpacked).timestamps_seconds, ts);
    assert_eq!(decode(&packed).timestamps_seconds, ts);
    // Mixed: one packed run followed by an unpacked element (the spec says concatenate).
    let mut mixed = packed.clone();
    f64_field(1, 0.3, &mut mixed);
    assert_eq!(decode(&mixed).timestamps_seconds, [0.0, 0.1, 0.2, 0.3]);
    // Our encoder writes timestamps unpacked, as the real files do: 3 x (key 0x09 + 8 bytes).
    let s = Scenario {
        timestamps_seconds: ts.to_vec(),
        ..Default::default()
    };
    assert_eq!(encode_scenario(&s), unpacked);
}

#[test]
fn lane_ids_and_objects_of_interest_both_encodings() {
    // Lane (feature 3 of MapFeature) with exit_lanes=10 packed [158, 300] and entry_lanes=9 unpacked [7, 8].
    let mut lane = Vec::new();
    let mut ids = Vec::new();
    varint(158, &mut ids);
    varint(300, &mut ids);
    bytes_field(10, &ids, &mut lane);
    int_field(9, 7, &mut lane);
    int_field(9, 8, &mut lane);
    let mut feat = Vec::new();
    int_field(1, 154, &mut feat);
    bytes_field(3, &lane, &mut feat);
    // Stop sign: lane=1 packed [5, 6] (real files have it unpacked).
    let mut stop = Vec::new();
    let mut sl = Vec::new();
    varint(5, &mut sl);
    varint(6, &mut sl);
    bytes_field(1, &sl, &mut stop);
    let mut feat2 = Vec::new();
    int_field(1, 9, &mut feat2);
    bytes_field(7, &stop, &mut feat2);
    let mut msg = Vec::new();
    bytes_field(8, &feat, &mut msg);
    bytes_field(8, &feat2, &mut msg);
    // objects_of_interest=4 unpacked 625 then packed [2694].
    int_field(4, 625, &mut msg);
    let mut oi = Vec::new();
    varint(2694, &mut oi);
    bytes_field(4, &oi, &mut msg);
    let s = decode(&msg);
    let l = s.map_features[0].as_lane().unwrap();
    assert_eq!(
        (l.exit_lanes.as_slice(), l.entry_lanes.as_slice()),
        (&[158, 300][..], &[7, 8][..])
    );
    match &s.map_features[1].kind {
        Some(MapFeatureKind::StopSign { lanes, .. }) => assert_eq!(lanes, &[5, 6]),
        k => panic!("{k:?}"),
    }
    assert_eq!(s.objects_of_interest, [625, 2694]);
}

#[test]
fn unknown_fields_and_field_order() {
    // An ObjectState with fields in descending order, plus unknown fields of every wire type.
    let mut st = Vec::new();
    int_field(11, 1, &mut st);
    f32_field(10, -0.5, &mut st);
    f32_field(9, 2.5, &mut st);
    f32_field(8, 1.25, &mut st);
    bytes_field(99, b"junk", &mut st); // unknown, length-delimited
    f32_field(7, 1.5, &mut st);
    f32_field(6, 1.9, &mut st);
    f32_field(5, 4.5, &mut st);
    int_field(1, 42, &mut st); // there is no field 1: unknown varint
    f64_field(4, -184.5, &mut st);
    f64_field(3, -6685.25, &mut st);
    f32_field(77, 3.0, &mut st); // unknown fixed32
    f64_field(2, -7792.0, &mut st);
    let mut track = Vec::new();
    bytes_field(3, &st, &mut track); // states before id and type
    int_field(2, 1, &mut track);
    int_field(1, 1580, &mut track);
    let mut msg = Vec::new();
    int_field(10, 0, &mut msg); // current_time_index before anything else
    bytes_field(3, &[], &mut msg); // unknown top-level field 3, length 0 (seen in a real file)
    bytes_field(12, b"laser bytes", &mut msg); // compressed_frame_laser_data: skipped
    bytes_field(2, &track, &mut msg);
    bytes_field(5, b"abc", &mut msg);
    f64_field(1, 0.0, &mut msg);
    let s = decode(&msg);
    assert_eq!(s.scenario_id, "abc");
    let t = &s.tracks[0];
    assert_eq!((t.id, t.object_type), (1580, ObjectType::Vehicle));
    let want = ObjectState {
        center_x: -7792.0,
        center_y: -6685.25,
        center_z: -184.5,
        length: 4.5,
        width: 1.9,
        height: 1.5,
        heading: 1.25,
        velocity_x: 2.5,
        velocity_y: -0.5,
        valid: true,
    };
    assert_eq!(t.states, [want]);
    assert!(s.validate().is_ok());
}

#[test]
fn negative_int32_and_empty_oneof() {
    let mut msg = Vec::new();
    // sdc_track_index = -1 as a 10-byte sign-extended varint.
    int_field(6, -1, &mut msg);
    assert_eq!(msg.len(), 11);
    // A map feature with only an id (empty oneof), and one with a driveway polygon.
    let mut f = Vec::new();
    int_field(1, 5, &mut f);
    bytes_field(8, &f, &mut msg);
    let mut pt = Vec::new();
    f64_field(1, 1.0, &mut pt);
    f64_field(2, 2.0, &mut pt);
    let mut poly = Vec::new();
    bytes_field(1, &pt, &mut poly);
    let mut f2 = Vec::new();
    int_field(1, -6, &mut f2);
    bytes_field(10, &poly, &mut f2);
    bytes_field(8, &f2, &mut msg);
    let s = decode(&msg);
    assert_eq!(s.sdc_track_index, -1);
    assert_eq!(s.map_features[0], MapFeature { id: 5, kind: None });
    assert_eq!(
        s.map_features[1],
        MapFeature {
            id: -6,
            kind: Some(MapFeatureKind::Driveway {
                polygon: vec![MapPoint {
                    x: 1.0,
                    y: 2.0,
                    z: 0.0
                }]
            })
        }
    );
    // Round trip through our encoder keeps both.
    assert_eq!(decode(&encode_scenario(&s)), s);
    // And our encoder's output parses as the prost message type too.
    let p: PScenario = prost::Message::decode(encode_scenario(&s).as_slice()).unwrap();
    assert_eq!(p.map_features.len(), 2);
}
