//! The FMU state as bytes (`fmi2SerializeFMUstate` / `fmi2DeSerializeFMUstate`).
//!
//! A saved state is everything an instance carries besides what it rebuilds: the values of all
//! parameters and inputs, the input slopes, the time and stop time, whether it is initialised,
//! the step-averaged outputs of the last step, and the mode's own state (its snapshot: the
//! contact mode's friction anchors, contact set and what the mobility coupling keeps of the last
//! step; the dynamics mode's integrated chain). The contact model is rebuilt from the
//! parameters, so a restored instance continues bit-identically.
//!
//! # Byte format, version 6 (all integers little-endian)
//!
//! | offset | size | field |
//! | --- | --- | --- |
//! | 0 | 8 | magic `FCSTATE` + NUL |
//! | 8 | 2 | format version (6) |
//! | 10 | 1 | lifecycle tag of the caller (the `fmi2` layer stores its state-machine state) |
//! | 11 | 1 | reserved, 0 |
//! | 12 | 4 | body length L |
//! | 16 | 38 | GUID of the instance's FMU (FootContact or FootDynamics), ASCII (`{…}`): values are stored in table order |
//! | 54 | L | body: [`Body`] in postcard encoding (serde) |
//! | 54 + L | 4 | CRC-32 (IEEE) of bytes 0 .. 54 + L |
//!
//! Decoding checks, in this order, and names what failed: length, magic, version, length
//! field, checksum, GUID, body, every value of the mode's snapshot finite (anchors, coupling
//! history, dynamics chain), then every value as if it were set (finite, bounds, enumeration
//! items), the input slopes, time and step means and, for an initialised state, the model
//! built from the parameters and (dynamics mode) that the chain fits it: the model's
//! formulation, as many coordinates and multipliers as it has, a unit shank orientation, a
//! step > 0, and that the saved mode is the instance's.
//!
//! # The body
//!
//! The body is a common part and a **mode-tagged** part: the mode's snapshot (`ModeSnapshot`) is
//! an enum, encoded by postcard as its variant index followed by the variant's fields, each the
//! mode's own serde type. The contact variant holds the contact state (16 anchors and the
//! contact-set bits) and the coupling history; the dynamics variant holds the physics crate's
//! `DynamicsSnapshot` as serde encodes it: the coordinates (themselves tagged by
//! formulation: natural q, q̇, q̈ and multipliers as length-prefixed vectors, or the minimal
//! formulation's MTP angle, speed, acceleration, Newton stiffness and drive sample), the two
//! friction-anchor sets, the step size, the dissipated totals and the last powers.
//!
//! # Extending it
//!
//! The framing never changes. A new mode adds a variant at the end, which leaves the bytes of the
//! existing variants valid, so the format version stays. The version changes when the encoding
//! of an existing part changes (a field added to a saved type, in the physics crate too); then
//! the decoder refuses other versions with a message naming both.

use model_description::Fmu;
use serde::{Deserialize, Serialize};

use super::cosimulation::{RestoredParts, SavedParts};
use super::inputs::INPUT_COUNT;
use super::mode::ModeSnapshot;
use super::outputs::Wrenches;
use super::variables::StoredValues;
use super::{Engine, EngineError, SetPhase, VariableStore};

pub const MAGIC: [u8; 8] = *b"FCSTATE\0";
/// 2: the dynamics variant carries `outputs_integrated` (and its chain the minimal
/// formulation's state); 3: the common part carries the mobility coupling's history; 4: that
/// history carries the host's other accelerations it measured; 5: the dynamics chain is the
/// snapshot's serde encoding instead of flat values; 6: the body's mode part is the mode's own
/// snapshot (the coupling history moved into the contact mode's, the dynamics mode's no longer
/// carries an unused contact state). Other versions are refused by name.
pub const FORMAT_VERSION: u16 = 6;
const GUID_LEN: usize = 38;
const HEADER_LEN: usize = 16 + GUID_LEN;
const CRC_LEN: usize = 4;

/// The body of a saved state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Body {
    common: Common,
    mode: ModeSnapshot,
}

/// What every mode carries.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Common {
    time: f64,
    stop_time: Option<f64>,
    /// Past `exit_initialization` (fixed parameters locked, model built).
    initialized: bool,
    values: StoredValues,
    /// du/dt of the Real inputs, in the engine's input order.
    input_slopes: Vec<f64>,
    step_mean: Option<Wrenches>,
}

/// The GUID of FMU `fmu`: a state is tagged with its instance's, so it is restored only into
/// an instance of the same FMU.
fn guid(fmu: Fmu) -> &'static str {
    static GUIDS: std::sync::OnceLock<[String; 2]> = std::sync::OnceLock::new();
    &GUIDS.get_or_init(|| Fmu::ALL.map(model_description::guid))[fmu as usize]
}

fn error(message: impl Into<String>) -> EngineError {
    EngineError::new(format!("not a usable FootContact FMU state: {}", message.into()))
}

/// The engine's state as bytes, with the caller's `lifecycle` tag.
pub fn encode(engine: &Engine, lifecycle: u8) -> Vec<u8> {
    let SavedParts { store, initialized, input_slopes, step_mean, time, stop_time, mode } = engine.saved();
    let guid = guid(store.fmu());
    let body = Body { common: Common { time, stop_time, initialized, values: store.stored_values(), input_slopes: input_slopes.to_vec(), step_mean }, mode };
    let body = postcard::to_allocvec(&body).expect("plain data always encodes");
    let mut bytes = Vec::with_capacity(HEADER_LEN + body.len() + CRC_LEN);
    bytes.extend_from_slice(&MAGIC);
    bytes.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    bytes.extend_from_slice(&[lifecycle, 0]);
    bytes.extend_from_slice(&(body.len() as u32).to_le_bytes());
    debug_assert_eq!(guid.len(), GUID_LEN);
    bytes.extend_from_slice(guid.as_bytes());
    bytes.extend_from_slice(&body);
    let crc = crc32fast::hash(&bytes);
    bytes.extend_from_slice(&crc.to_le_bytes());
    bytes
}

/// The engine (of the FMU whose GUID the state carries) and lifecycle tag saved in `bytes`;
/// every defect is an error naming it.
pub fn decode(bytes: &[u8]) -> Result<(Engine, u8), EngineError> {
    let minimum = HEADER_LEN + CRC_LEN;
    if bytes.len() < minimum {
        return Err(error(format!("{} bytes, shorter than the {minimum}-byte frame (truncated?)", bytes.len())));
    }
    if bytes[..8] != MAGIC {
        return Err(error(format!("it does not start with the magic bytes {:?} (foreign data)", String::from_utf8_lossy(&MAGIC[..7]))));
    }
    let version = u16::from_le_bytes([bytes[8], bytes[9]]);
    if version != FORMAT_VERSION {
        return Err(error(format!("format version {version}; this build reads version {FORMAT_VERSION}")));
    }
    let lifecycle = bytes[10];
    let body_len = u32::from_le_bytes(bytes[12..16].try_into().expect("4 bytes")) as usize;
    let expected = HEADER_LEN.checked_add(body_len).and_then(|n| n.checked_add(CRC_LEN));
    if expected != Some(bytes.len()) {
        return Err(error(format!(
            "{} bytes, but its header announces a body of {body_len} bytes ({} in all): truncated or padded",
            bytes.len(),
            HEADER_LEN as u64 + body_len as u64 + CRC_LEN as u64
        )));
    }
    let (framed, crc) = bytes.split_at(HEADER_LEN + body_len);
    let stored = u32::from_le_bytes(crc.try_into().expect("4 bytes"));
    let computed = crc32fast::hash(framed);
    if stored != computed {
        return Err(error(format!("checksum mismatch (stored {stored:08x}, computed {computed:08x}): the bytes are corrupted")));
    }
    let saved_guid = String::from_utf8_lossy(&bytes[16..HEADER_LEN]);
    let Some(fmu) = Fmu::ALL.into_iter().find(|&f| saved_guid == guid(f)) else {
        return Err(error(format!(
            "saved by a build with GUID {saved_guid}; this one's are {} (FootContact) and {} (FootDynamics)",
            guid(Fmu::Contact),
            guid(Fmu::Dynamics)
        )));
    };
    let body: Body = postcard::from_bytes(&framed[HEADER_LEN..]).map_err(|e| error(format!("the body does not decode: {e}")))?;
    Ok((engine_from(fmu, body)?, lifecycle))
}

fn engine_from(fmu: Fmu, body: Body) -> Result<Engine, EngineError> {
    let Body { common, mode } = body;
    match &mode {
        ModeSnapshot::Contact(contact) => {
            if contact.state.anchors.iter().any(|a| a.point.iter().any(|x| !x.is_finite())) {
                return Err(error("an anchor point is not finite"));
            }
            let history_valid = contact.coupling.is_none_or(|h| {
                let values = h.twist.iter().chain(&h.wrench).chain(h.positions.iter().flatten()).chain(h.orientations.iter().flatten());
                h.step > 0.0 && h.step.is_finite() && values.copied().all(f64::is_finite)
            });
            if !history_valid {
                return Err(error("the mobility coupling's history is not finite"));
            }
        }
        ModeSnapshot::Dynamics(dynamics) => {
            if !dynamics.chain.is_finite() {
                return Err(error("a value of the dynamics state is not finite"));
            }
        }
    }
    let store = VariableStore::from_stored_values(fmu, &common.values).map_err(|e| error(e.message))?;
    let input_slopes: [f64; INPUT_COUNT] = common
        .input_slopes
        .try_into()
        .map_err(|v: Vec<f64>| error(format!("{} input slopes, this FMU has {INPUT_COUNT} inputs", v.len())))?;
    if input_slopes.iter().any(|s| !s.is_finite()) {
        return Err(error("an input slope is not a finite number"));
    }
    // A step may end past stopTime by the communication-point tolerance (do_step allows it).
    let past_stop = |stop: f64| !(common.time <= stop + super::COMMUNICATION_POINT_TOLERANCE * stop.abs().max(1.0));
    if !common.time.is_finite() || common.stop_time.is_some_and(past_stop) {
        return Err(error(format!("time {} / stop time {:?} are not a valid time span", common.time, common.stop_time)));
    }
    let means_finite = common.step_mean.is_none_or(|m| {
        [m.grf_force, m.grf_moment, m.hindfoot_force, m.hindfoot_moment, m.toes_force, m.toes_moment]
            .iter()
            .flatten()
            .all(|x| x.is_finite())
    });
    if !means_finite {
        return Err(error("a step-averaged output is not finite"));
    }
    let phase = if common.initialized { SetPhase::Stepping } else { SetPhase::Configuring };
    Engine::restored(RestoredParts {
        store,
        phase,
        input_slopes,
        step_mean: common.step_mean,
        time: common.time,
        stop_time: common.stop_time,
        mode: &mode,
    })
    .map_err(|e| error(format!("its parameters do not make a valid model: {}", e.message)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::{Coordinates, DynamicsSnapshot, State};
    use model_description::{Choice, Fmu, FormulationChoice};

    fn vr(name: &str) -> u32 {
        model_description::value_reference(name).unwrap()
    }

    /// An engine stepped into contact with the anchor law, with slopes set.
    fn stepped() -> Engine {
        let mut e = Engine::new(Fmu::Contact);
        e.set_integers(&[vr("contact.friction_law")], &[4]).unwrap();
        e.setup_experiment(0.0, Some(3.0)).unwrap();
        e.exit_initialization().unwrap();
        e.set_reals(&[vr("hindfoot.position.y"), vr("toes.position.y")], &[0.03, 0.04]).unwrap();
        e.set_input_derivatives(&[vr("hindfoot.position.x")], &[1], &[0.01]).unwrap();
        e.do_step(0.0, 0.01).unwrap();
        e
    }

    #[test]
    fn round_trip_is_exact_and_continues_identically() {
        let mut original = stepped();
        let bytes = encode(&original, 7);
        let (mut copy, tag) = decode(&bytes).unwrap();
        assert_eq!(tag, 7);
        assert_eq!(encode(&copy, 7), bytes, "decode then encode gives the same bytes");
        assert!(copy.contact_state().anchors.iter().any(|a| a.attached));
        for k in 1..20 {
            let t = 0.01 * k as f64;
            original.do_step(t, 0.01).unwrap();
            copy.do_step(t, 0.01).unwrap();
        }
        let fx = vr("grf.force.x");
        assert_eq!(original.get_real(fx).unwrap().to_bits(), copy.get_real(fx).unwrap().to_bits());
        assert_eq!(encode(&original, 0), encode(&copy, 0));
    }

    /// With the mobility coupling the state carries what the last step leaves it (poses, twists,
    /// step, held wrench, the host's other accelerations it measured): a restored copy continues
    /// bit-identically.
    #[test]
    fn a_coupled_instance_continues_identically_after_a_round_trip() {
        let mut original = Engine::new(Fmu::Contact);
        let mobility: Vec<u32> = ["coupling.mobility[2,2]", "coupling.mobility[2,8]", "coupling.mobility[8,8]"].map(vr).to_vec();
        original.set_reals(&mobility, &[0.5, 0.5, 0.5]).unwrap();
        original.setup_experiment(0.0, None).unwrap();
        original.exit_initialization().unwrap();
        let heights = [vr("hindfoot.position.y"), vr("toes.position.y"), vr("hindfoot.velocity.y"), vr("toes.velocity.y")];
        let drive = |e: &mut Engine, k: usize| {
            let t = 0.002 * k as f64;
            let y = 0.03 - 0.2 * t;
            e.set_reals(&heights, &[y, y, -0.2, -0.2]).unwrap();
            e.do_step(t, 0.002).unwrap();
        };
        for k in 0..5 {
            drive(&mut original, k);
        }
        let bytes = encode(&original, 0);
        let (mut copy, _) = decode(&bytes).unwrap();
        assert!(copy.mode().contact().expect("contact mode").coupling_history.is_some_and(|h| h.other.is_some()), "a continued motion: the trend's history is saved too");
        for k in 5..15 {
            drive(&mut original, k);
            drive(&mut copy, k);
        }
        let fy = vr("grf.mean_force.y");
        assert!(original.get_real(fy).unwrap() > 0.0, "in contact");
        assert_eq!(original.get_real(fy).unwrap().to_bits(), copy.get_real(fy).unwrap().to_bits());
        assert_eq!(encode(&original, 0), encode(&copy, 0));
    }

    #[test]
    fn truncated_foreign_corrupted_and_other_build_bytes_are_refused_with_a_reason() {
        let bytes = encode(&stepped(), 2);
        let message = |b: &[u8]| decode(b).unwrap_err().message;
        assert!(message(&bytes[..10]).contains("shorter than"));
        assert!(message(&bytes[..bytes.len() - 1]).contains("truncated"));
        let mut padded = bytes.clone();
        padded.push(0);
        assert!(message(&padded).contains("padded"));
        assert!(message(b"PK\x03\x04 this is a zip file, not a state....................................").contains("magic"));
        let mut corrupted = bytes.clone();
        corrupted[HEADER_LEN + 5] ^= 0x40;
        assert!(message(&corrupted).contains("checksum"));
        let mut version = bytes.clone();
        version[8] = 9;
        assert!(message(&version).contains("version 9"));
        // A different table (GUID) with a valid checksum.
        let mut other = bytes.clone();
        other[20] = if other[20] == b'0' { b'1' } else { b'0' };
        let n = other.len() - CRC_LEN;
        let crc = crc32fast::hash(&other[..n]);
        other[n..].copy_from_slice(&crc.to_le_bytes());
        assert!(message(&other).contains("GUID"));
    }

    fn body_of(engine: &Engine) -> Body {
        let bytes = encode(engine, 0);
        postcard::from_bytes(&bytes[HEADER_LEN..bytes.len() - CRC_LEN]).unwrap()
    }

    /// The error decoding `engine`'s state with its body changed by `mutate` in a valid frame.
    fn reframed_error(engine: &Engine, mutate: &dyn Fn(&mut Body)) -> String {
        let bytes = encode(engine, 0);
        let mut body = body_of(engine);
        mutate(&mut body);
        let body = postcard::to_allocvec(&body).unwrap();
        let mut out = bytes[..HEADER_LEN].to_vec();
        out[12..16].copy_from_slice(&(body.len() as u32).to_le_bytes());
        out.extend_from_slice(&body);
        let crc = crc32fast::hash(&out);
        out.extend_from_slice(&crc.to_le_bytes());
        decode(&out).unwrap_err().message
    }

    #[test]
    fn a_valid_frame_around_bad_values_is_refused() {
        let engine = stepped();
        let reframe = |mutate: &dyn Fn(&mut Body)| reframed_error(&engine, mutate);
        assert!(reframe(&|b| b.common.values.reals[0] = f64::NAN).contains("hindfoot.position.x"));
        assert!(reframe(&|b| {
            b.common.values.reals.pop();
        })
        .contains("fewer Real"));
        assert!(reframe(&|b| b.common.input_slopes.push(0.0)).contains("input slopes"));
        assert!(reframe(&|b| {
            let ModeSnapshot::Contact(c) = &mut b.mode else { panic!("contact mode") };
            c.state.anchors[0].point[0] = f64::INFINITY;
        })
        .contains("anchor"));
    }

    /// An engine in dynamics mode in the given formulation, one step in.
    fn dynamics(formulation: FormulationChoice) -> Engine {
        let mut e = Engine::new(Fmu::Dynamics);
        e.set_integers(&[vr("dynamics.formulation")], &[formulation.code()]).unwrap();
        e.set_reals(&[vr("mtp.start_angle"), vr("knee.position.y"), vr("knee.velocity.x")], &[0.3, 0.54, 0.2]).unwrap();
        e.setup_experiment(0.0, Some(1.0)).unwrap();
        e.exit_initialization().unwrap();
        e.do_step(0.0, 0.002).unwrap();
        e
    }

    fn chain(body: &mut Body) -> &mut DynamicsSnapshot {
        match &mut body.mode {
            ModeSnapshot::Dynamics(d) => &mut d.chain,
            ModeSnapshot::Contact(_) => panic!("dynamics mode"),
        }
    }

    #[test]
    fn a_chain_of_the_other_formulation_is_refused() {
        let (minimal, natural) = (dynamics(FormulationChoice::Minimal), dynamics(FormulationChoice::Natural));
        for (engine, other) in [(&minimal, &natural), (&natural, &minimal)] {
            let foreign = chain(&mut body_of(other)).clone();
            let message = reframed_error(engine, &|b| *chain(b) = foreign.clone());
            assert!(message.contains("other formulation"), "{message}");
        }
    }

    #[test]
    fn a_chain_of_wrong_lengths_or_with_a_non_finite_value_is_refused() {
        let engine = dynamics(FormulationChoice::Natural);
        let natural = |b: &mut Body| match &mut chain(b).coordinates {
            Coordinates::Natural(s) => s.clone(),
            Coordinates::Minimal(_) => panic!("natural formulation"),
        };
        let set = |b: &mut Body, s: State| chain(b).coordinates = Coordinates::Natural(s);
        let message = reframed_error(&engine, &|b| {
            let mut s = natural(b);
            s.q = s.q.rows(0, 3).into_owned();
            set(b, s);
        });
        assert!(message.contains("does not fit this model"), "{message}");
        let message = reframed_error(&engine, &|b| {
            let mut s = natural(b);
            s.multipliers = s.multipliers.push(0.0);
            set(b, s);
        });
        assert!(message.contains("does not fit this model"), "{message}");
        let message = reframed_error(&engine, &|b| {
            let mut s = natural(b);
            s.qdd[0] = f64::NAN;
            set(b, s);
        });
        assert!(message.contains("not finite"), "{message}");
    }
}
