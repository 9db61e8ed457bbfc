//! `egodrive-sim`: render episodes to PNG/GIF, benchmark the simulator, evaluate drivers.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand, ValueEnum};
use egodrive_shared::weights::AlignedBytes;
use egodrive_sim::drivers::Driver;
use egodrive_sim::eval::evaluate;
use egodrive_sim::export::{GifRecorder, write_png};
use egodrive_sim::viewer::{FRAME_HEIGHT, FRAME_WIDTH, draw_frame};
use egodrive_sim::{BaselineDriver, PolicyDriver, RandomDriver, SimConfig, VecEnv};

#[derive(Parser)]
#[command(name = "egodrive-sim", about = "egodrive's proving-ground simulator")]
struct Cli {
    /// Simulator config (TOML); missing keys take their defaults.
    #[arg(long, global = true)]
    config: Option<PathBuf>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum DriverKind {
    /// The scripted baseline with privileged ground truth.
    Baseline,
    /// Uniform random actions.
    Random,
}

#[derive(Subcommand)]
enum Command {
    /// Write PNG frames and an animated GIF of an episode.
    Render {
        /// Output folder.
        #[arg(long, default_value = "sim-render")]
        out: PathBuf,
        /// Reset seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Decisions to simulate.
        #[arg(long, default_value_t = 400)]
        steps: u32,
        /// Agent to follow.
        #[arg(long, default_value_t = 0)]
        agent: usize,
        /// Driver, unless a policy file is given.
        #[arg(long, value_enum, default_value_t = DriverKind::Baseline)]
        driver: DriverKind,
        /// Policy weight file to drive with (through the runtime).
        #[arg(long)]
        policy: Option<PathBuf>,
        /// Write a PNG every this many decisions.
        #[arg(long, default_value_t = 50)]
        png_every: u32,
        /// Add a GIF frame every this many decisions.
        #[arg(long, default_value_t = 2)]
        gif_every: u32,
    },
    /// Print agent decision-steps per second on one thread.
    Bench {
        /// Agents.
        #[arg(long, default_value_t = 5)]
        agents: usize,
        /// Decisions.
        #[arg(long, default_value_t = 2000)]
        steps: u32,
        /// Reset seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Driver producing the commands (its time is reported apart).
        #[arg(long, value_enum, default_value_t = DriverKind::Baseline)]
        driver: DriverKind,
    },
    /// Serve the world over iceoryx2 to `egodrive-node` and a trainer (hardware-in-the-loop),
    /// until `--max-steps`, SIGINT or SIGTERM; then print the summary and leave the domain.
    Serve {
        /// iceoryx2 domain: only processes of the same domain see each other.
        #[arg(long, default_value = "default")]
        domain: String,
        /// Lock-step (wait for each step's commands) or real time (configured decision rate).
        #[arg(long, value_enum, default_value_t = PaceArg::LockStep)]
        pace: PaceArg,
        /// Blocking (events) or busy-poll waiting.
        #[arg(long, value_enum, default_value_t = WaitArg::Blocking)]
        wait: WaitArg,
        /// First reset seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Stop after this many decisions.
        #[arg(long)]
        max_steps: Option<u64>,
    },
    /// Lap completion, collisions and mean return of a driver over seeded episodes.
    Eval {
        /// Seeds 0..N (each gives one episode per agent).
        #[arg(long, default_value_t = 4)]
        seeds: u64,
        /// Driver.
        #[arg(long, value_enum, default_value_t = DriverKind::Baseline)]
        driver: DriverKind,
    },
}

fn load_config(path: Option<&Path>) -> Result<SimConfig> {
    let Some(path) = path else { return Ok(SimConfig::default()) };
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let config: SimConfig = toml::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    config.validate()?;
    Ok(config)
}

fn make_driver(kind: DriverKind, seed: u64) -> Box<dyn Driver> {
    match kind {
        DriverKind::Baseline => Box::new(BaselineDriver::default()),
        DriverKind::Random => Box::new(RandomDriver::new(seed)),
    }
}

fn render(config: SimConfig, args: RenderArgs) -> Result<()> {
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let mut env = VecEnv::new(config)?;
    if args.agent >= env.len() {
        bail!("--agent {} but only {} agents", args.agent, env.len());
    }
    env.reset(args.seed);
    let weights = match &args.policy {
        Some(p) => {
            Some(AlignedBytes::from_slice(&std::fs::read(p).with_context(|| format!("reading {}", p.display()))?))
        }
        None => None,
    };
    let mut driver: Box<dyn Driver + '_> = match &weights {
        Some(w) => {
            Box::new(PolicyDriver::new(w.as_bytes(), &env).map_err(|e| anyhow::anyhow!("loading the policy: {e}"))?)
        }
        None => make_driver(args.driver, args.seed),
    };
    let gif_path = args.out.join("episode.gif");
    let mut gif = GifRecorder::create(&gif_path, FRAME_WIDTH, FRAME_HEIGHT)?;
    let mut pngs = 0;
    for step in 0..=args.steps {
        if step % args.gif_every.max(1) == 0 || step % args.png_every.max(1) == 0 {
            let canvas = draw_frame(env.world(), args.agent, &env.observations()[args.agent].image);
            if step % args.gif_every.max(1) == 0 {
                gif.add(&canvas, (10 * args.gif_every).min(u16::MAX as u32) as u16)?;
            }
            if step % args.png_every.max(1) == 0 {
                write_png(&args.out.join(format!("frame_{step:05}.png")), &canvas)?;
                pngs += 1;
            }
        }
        if step == args.steps {
            break;
        }
        let commands = driver.commands(&env);
        let steps = env.step(&commands)?;
        if let Some(s) = steps.get(args.agent)
            && s.done()
        {
            println!(
                "step {step}: agent {} episode ended: return {:.1}, laps {}, collided {}, off road {}",
                args.agent, s.episode_return, s.laps_completed, s.collided, s.off_road
            );
        }
    }
    drop(gif);
    println!("wrote {pngs} PNG frames and {} to {}", gif_path.display(), args.out.display());
    Ok(())
}

struct RenderArgs {
    out: PathBuf,
    seed: u64,
    steps: u32,
    agent: usize,
    driver: DriverKind,
    policy: Option<PathBuf>,
    png_every: u32,
    gif_every: u32,
}

fn bench(mut config: SimConfig, agents: usize, steps: u32, seed: u64, kind: DriverKind) -> Result<()> {
    config.agents = agents;
    let mut env = VecEnv::new(config)?;
    env.reset(seed);
    let mut driver = make_driver(kind, seed);
    let (mut env_s, mut driver_s) = (0.0f64, 0.0f64);
    let mut rejected = 0u64;
    let mut episodes = 0u64;
    for _ in 0..steps {
        let t0 = Instant::now();
        let commands = driver.commands(&env);
        let t1 = Instant::now();
        let out = env.step(&commands)?;
        let t2 = Instant::now();
        rejected += out.iter().filter(|s| !s.controller.is_accepted()).count() as u64;
        episodes += out.iter().filter(|s| s.done()).count() as u64;
        driver_s += (t1 - t0).as_secs_f64();
        env_s += (t2 - t1).as_secs_f64();
    }
    let agent_steps = agents as f64 * steps as f64;
    println!(
        "agents {agents}, decisions {steps}, physics {} Hz, decisions {} Hz",
        env.config().physics_hz,
        env.config().decision_hz
    );
    println!("simulator (physics, controller, camera, noise, reward, spawn): {:.0} agent-steps/s", agent_steps / env_s);
    println!("simulator + driver: {:.0} agent-steps/s", agent_steps / (env_s + driver_s));
    println!("rejected {rejected} of {} trajectories, {episodes} episodes ended", agent_steps as u64);
    let mut counts = egodrive_sim::RejectionCounts::default();
    for agent in env.agents() {
        counts.add(agent.controller.rejections());
    }
    for reason in egodrive_sim::RejectReason::ALL {
        if counts.get(reason) > 0 {
            println!("  {reason}: {}", counts.get(reason));
        }
    }
    Ok(())
}

fn eval(mut config: SimConfig, seeds: u64, kind: DriverKind) -> Result<()> {
    config.agents = config.agents.max(1);
    let mut env = VecEnv::new(config)?;
    let mut driver = make_driver(kind, 12345);
    let seeds: Vec<u64> = (0..seeds).collect();
    let summary = evaluate(&mut env, driver.as_mut(), &seeds)?;
    println!(
        "episodes {}: lap completed without collision {:.1}%, collisions {:.1}%, off road {:.1}%, \
         stalled {:.1}%, rejected {:.1}% of trajectories, mean return {:.2}, mean distance {:.0} m",
        summary.episodes.len(),
        100.0 * summary.lap_completion_rate(),
        100.0 * summary.collision_rate(),
        100.0 * summary.off_road_rate(),
        100.0 * summary.stall_rate(),
        100.0 * summary.rejection_rate(),
        summary.mean_return(),
        summary.mean_distance()
    );
    for e in &summary.episodes {
        println!(
            "  seed {} agent {}: {} steps, {:.0} m, return {:.1}, lap at {:?}, collided {}, off road {}, stalled {}, rejections {}",
            e.seed,
            e.agent,
            e.steps,
            e.distance,
            e.total_return,
            e.lap_step,
            e.collided,
            e.off_road,
            e.stalled,
            e.rejections
        );
    }
    Ok(())
}

fn run(cli: Cli) -> Result<()> {
    let config = load_config(cli.config.as_deref())?;
    match cli.command {
        Command::Render { out, seed, steps, agent, driver, policy, png_every, gif_every } => {
            render(config, RenderArgs { out, seed, steps, agent, driver, policy, png_every, gif_every })
        }
        Command::Bench { agents, steps, seed, driver } => bench(config, agents, steps, seed, driver),
        Command::Eval { seeds, driver } => eval(config, seeds, driver),
        Command::Serve { domain, pace, wait, seed, max_steps } => serve(config, domain, pace, wait, seed, max_steps),
    }
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum PaceArg {
    /// Wait for step k's commands before stepping.
    LockStep,
    /// Step at the configured decision rate; late agents are marked missed.
    RealTime,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum WaitArg {
    /// Sleep on iceoryx2 events.
    Blocking,
    /// Spin on the subscribers.
    BusyPoll,
}

fn serve(
    config: SimConfig,
    domain: String,
    pace: PaceArg,
    wait: WaitArg,
    seed: u64,
    max_steps: Option<u64>,
) -> Result<()> {
    use egodrive_sim::serve::{Pace, ServeOptions, WaitMode};
    // Before the world and the services exist, so a signal never finds the default action.
    let stop = egodrive_ipc::shutdown::stop_on_termination_signals()?;
    let opts = ServeOptions {
        domain: domain.parse()?,
        pace: match pace {
            PaceArg::LockStep => Pace::LockStep,
            PaceArg::RealTime => Pace::RealTime,
        },
        wait: match wait {
            WaitArg::Blocking => WaitMode::Blocking,
            WaitArg::BusyPoll => WaitMode::BusyPoll,
        },
        seed,
        max_steps,
    };
    let stats = egodrive_sim::serve::serve(config, &opts, stop)?;
    println!(
        "served {} steps ({} agent-steps missed, {} resets, {} commands rejected by the controller)",
        stats.steps, stats.missed, stats.resets, stats.rejected
    );
    Ok(())
}

fn main() -> ExitCode {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("warn")).init();
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("egodrive-sim: {e:#}");
            ExitCode::FAILURE
        }
    }
}
