//! `gaitflow robot info|fk|dynamics`: inspect a URDF robot model (mass, CoG, frame poses,
//! mass matrix and bias forces) so it can be compared with other tools.

use anyhow::{Result, anyhow, bail};
use clap::{Args, Subcommand};
use gaitflow_blocks::model::{Configuration, Dynamics, Kinematics, Model};
use nalgebra::{DMatrix, DVector};
use serde_json::{Value as Json, json};
use std::path::PathBuf;

#[derive(Subcommand)]
pub enum RobotCmd {
    /// Name, total mass, joints with limits, frames, CoG in the zero configuration.
    Info(RobotArgs),
    /// World poses of every frame and the CoG at a configuration.
    Fk(RobotArgs),
    /// Mass matrix M(q) and bias forces h(q, q̇) (ν = [base ω; base v; q̇], base twist in body coordinates).
    Dynamics(RobotArgs),
}

#[derive(Args)]
pub struct RobotArgs {
    /// The robot model.
    #[arg(long, default_value = "graphs/robots/lola.urdf")]
    urdf: PathBuf,
    /// Joint angles in URDF joint order, comma-separated (default: all zero). The base link
    /// sits at the world origin.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    q: Vec<f64>,
    /// Generalised velocity ν (6 base + one per joint), comma-separated (default: zero).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    qd: Vec<f64>,
    /// Print JSON instead of text.
    #[arg(long)]
    json: bool,
}

fn vec3(v: &nalgebra::Vector3<f64>) -> Json {
    json!([v.x, v.y, v.z])
}

fn configuration(m: &Model, a: &RobotArgs) -> Result<Configuration> {
    let mut q = Configuration::zero(m);
    if !a.q.is_empty() {
        if a.q.len() != m.n_joints() {
            bail!("--q has {} values; the model {} has {} joints (in URDF order: {})", a.q.len(), m.name(), m.n_joints(), joint_names(m));
        }
        if let Some(i) = a.q.iter().position(|x| !x.is_finite()) {
            bail!("--q value {} (joint {}) is not a finite number", i + 1, m.joints()[i].name);
        }
        q.joints = DVector::from_column_slice(&a.q);
    }
    Ok(q)
}

fn joint_names(m: &Model) -> String {
    m.joints().iter().map(|j| j.name.as_str()).collect::<Vec<_>>().join(", ")
}

fn velocity(m: &Model, a: &RobotArgs) -> Result<DVector<f64>> {
    if a.qd.is_empty() {
        return Ok(DVector::zeros(m.nv()));
    }
    if a.qd.len() != m.nv() {
        bail!("--qd has {} values; expected {} (6 base velocities + {} joint rates)", a.qd.len(), m.nv(), m.n_joints());
    }
    if a.qd.iter().any(|x| !x.is_finite()) {
        bail!("--qd contains a value that is not a finite number");
    }
    Ok(DVector::from_column_slice(&a.qd))
}

fn matrix(m: &DMatrix<f64>) -> Json {
    Json::Array((0..m.nrows()).map(|r| Json::Array((0..m.ncols()).map(|c| json!(m[(r, c)])).collect())).collect())
}

pub fn run(cmd: RobotCmd) -> Result<()> {
    let (a, what) = match &cmd {
        RobotCmd::Info(a) => (a, "info"),
        RobotCmd::Fk(a) => (a, "fk"),
        RobotCmd::Dynamics(a) => (a, "dynamics"),
    };
    let m = Model::from_urdf_file(&a.urdf).map_err(|e| anyhow!("{e}"))?;
    let q = configuration(&m, a)?;
    let mut kin = Kinematics::new(&m);
    kin.update(&m, &q).map_err(|e| anyhow!("{e}"))?;
    let out = match what {
        "info" => json!({
            "name": m.name(),
            "total_mass_kg": m.total_mass(),
            "n_joints": m.n_joints(),
            "nv": m.nv(),
            "cog_zero_m": vec3(&kin.com()),
            "joints": m.joints().iter().map(|j| json!({
                "name": j.name, "axis": vec3(&j.axis), "lower_rad": j.limits.lower, "upper_rad": j.limits.upper,
                "velocity_rad_per_s": j.limits.velocity, "effort_nm": j.limits.effort})).collect::<Vec<_>>(),
            "frames": m.frames().iter().map(|f| f.name.as_str()).collect::<Vec<_>>(),
        }),
        "fk" => {
            let frames: serde_json::Map<String, Json> = m
                .frames()
                .iter()
                .zip(kin.frame_poses())
                .map(|(f, p)| {
                    let r = p.rotation;
                    (f.name.clone(), json!({"position_m": vec3(&p.translation.vector), "quaternion_wxyz": [r.w, r.i, r.j, r.k]}))
                })
                .collect();
            json!({"cog_m": vec3(&kin.com()), "frames": frames})
        }
        _ => {
            let v = velocity(&m, a)?;
            let mut dynm = Dynamics::new(&m);
            let mut mm = DMatrix::zeros(m.nv(), m.nv());
            let mut h = DVector::zeros(m.nv());
            dynm.mass_matrix(&m, &q, &mut mm).map_err(|e| anyhow!("{e}"))?;
            dynm.bias_forces(&m, &q, &v, &mut h).map_err(|e| anyhow!("{e}"))?;
            json!({"nv": m.nv(), "mass_matrix": matrix(&mm), "bias_forces": h.iter().collect::<Vec<_>>()})
        }
    };
    if a.json {
        println!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(());
    }
    match what {
        "info" => {
            println!(
                "{}: {:.3} kg, {} joints (ν ∈ R^{}), CoG at the zero pose {:?} m (base link at the world origin)",
                m.name(),
                m.total_mass(),
                m.n_joints(),
                m.nv(),
                kin.com().as_slice()
            );
            println!("{:<18} {:>9} {:>9} {:>10} {:>9}", "joint", "lower", "upper", "rad/s", "N m");
            for j in m.joints() {
                println!(
                    "{:<18} {:>9.3} {:>9.3} {:>10.2} {:>9.1}",
                    j.name, j.limits.lower, j.limits.upper, j.limits.velocity, j.limits.effort
                );
            }
        }
        "fk" => {
            println!("CoG {:?} m", kin.com().as_slice());
            for (f, p) in m.frames().iter().zip(kin.frame_poses()) {
                let t = p.translation.vector;
                println!("{:<22} {:>9.4} {:>9.4} {:>9.4}", f.name, t.x, t.y, t.z);
            }
        }
        _ => println!("{}", serde_json::to_string(&out)?),
    }
    Ok(())
}
