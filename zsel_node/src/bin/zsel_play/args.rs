//! Command-line parsing of zsel_play (subcommand, bag path, options); an unknown or
//! malformed option is an error naming it.

use anyhow::{anyhow, bail, Context, Result};

pub const USAGE: &str = "\
usage:
  zsel_play info BAG
  zsel_play repair BAG OUT
  zsel_play agent BAG (--model DIR | --init-seed N) [--out ACTIONS.mcap] [--rerun connect|URL|FILE.rrd]
                 [--camera-topic camera/image_raw] [--sample SEED] [--resolution 128] [--with-inputs]
                 [--goal-label TEXT | --goal-image FILE.png]   (a goal for bags without goal topics)
  zsel_play publish BAG [--rate 1.0] [--delay-ms 1000] [--topics a,b]
";

/// Options of `zsel_play agent`.
#[derive(Debug, Default)]
pub struct AgentOptions {
    pub bag: String,
    pub model: Option<String>,
    pub init_seed: Option<u64>,
    pub resolution: usize,
    pub out: Option<String>,
    pub rerun: Option<String>,
    pub camera_topic: String,
    pub sample_seed: Option<u64>,
    pub with_inputs: bool,
    /// A goal given on the command line (for robot bags without goal topics).
    pub goal_label: Option<String>,
    /// A goal photo (PNG/JPEG file) given on the command line.
    pub goal_image: Option<String>,
}

/// Options of `zsel_play publish`.
#[derive(Debug, Default)]
#[cfg_attr(not(feature = "ros"), allow(dead_code))]
pub struct PublishOptions {
    pub bag: String,
    pub rate: f64,
    pub delay_ms: u64,
    pub topics: Option<Vec<String>>,
}

/// What to do.
#[derive(Debug)]
pub enum Command {
    Help,
    Info {
        bag: String,
    },
    Repair {
        bag: String,
        out: String,
    },
    Agent(AgentOptions),
    #[cfg_attr(not(feature = "ros"), allow(dead_code))]
    Publish(PublishOptions),
}

impl Command {
    /// Parses the arguments after the program name.
    pub fn parse(argv: &[String]) -> Result<Command> {
        let Some(sub) = argv.first() else {
            bail!("no command given\n{USAGE}")
        };
        let rest = &argv[1..];
        let positional: Vec<&String> = rest.iter().take_while(|a| !a.starts_with("--")).collect();
        let mut opts = rest[positional.len()..].iter();
        let bag = || {
            positional
                .first()
                .map(|s| s.to_string())
                .ok_or_else(|| anyhow!("`{sub}` needs a BAG path\n{USAGE}"))
        };
        let value = |name: &str, opts: &mut std::slice::Iter<'_, String>| -> Result<String> {
            opts.next()
                .cloned()
                .ok_or_else(|| anyhow!("option {name} needs a value"))
        };
        match sub.as_str() {
            "-h" | "--help" | "help" => Ok(Command::Help),
            "info" => {
                if let Some(extra) = opts.next() {
                    bail!("`info` takes no option {extra:?}");
                }
                Ok(Command::Info { bag: bag()? })
            }
            "repair" => {
                let out = positional
                    .get(1)
                    .ok_or_else(|| anyhow!("`repair` needs BAG and OUT"))?
                    .to_string();
                Ok(Command::Repair { bag: bag()?, out })
            }
            "agent" => {
                let mut o = AgentOptions {
                    bag: bag()?,
                    resolution: 128,
                    camera_topic: "camera/image_raw".into(),
                    ..AgentOptions::default()
                };
                while let Some(name) = opts.next() {
                    match name.as_str() {
                        "--model" => o.model = Some(value(name, &mut opts)?),
                        "--init-seed" => {
                            o.init_seed = Some(number(name, &value(name, &mut opts)?)?)
                        }
                        "--resolution" => o.resolution = number(name, &value(name, &mut opts)?)?,
                        "--out" => o.out = Some(value(name, &mut opts)?),
                        "--rerun" => o.rerun = Some(value(name, &mut opts)?),
                        "--camera-topic" => o.camera_topic = value(name, &mut opts)?,
                        "--sample" => o.sample_seed = Some(number(name, &value(name, &mut opts)?)?),
                        "--with-inputs" => o.with_inputs = true,
                        "--goal-label" => o.goal_label = Some(value(name, &mut opts)?),
                        "--goal-image" => o.goal_image = Some(value(name, &mut opts)?),
                        other => bail!("unknown option {other:?} for `agent`\n{USAGE}"),
                    }
                }
                if o.goal_label.is_some() && o.goal_image.is_some() {
                    bail!("give at most one of --goal-label and --goal-image");
                }
                if o.model.is_some() == o.init_seed.is_some() {
                    bail!("`agent` needs exactly one of --model DIR or --init-seed N (untrained weights)");
                }
                Ok(Command::Agent(o))
            }
            "publish" => {
                let mut o = PublishOptions {
                    bag: bag()?,
                    rate: 1.0,
                    delay_ms: 1000,
                    topics: None,
                };
                while let Some(name) = opts.next() {
                    match name.as_str() {
                        "--rate" => o.rate = number(name, &value(name, &mut opts)?)?,
                        "--delay-ms" => o.delay_ms = number(name, &value(name, &mut opts)?)?,
                        "--topics" => {
                            o.topics = Some(
                                value(name, &mut opts)?
                                    .split(',')
                                    .map(str::to_string)
                                    .collect(),
                            )
                        }
                        other => bail!("unknown option {other:?} for `publish`\n{USAGE}"),
                    }
                }
                if !(o.rate.is_finite() && o.rate > 0.0) {
                    bail!("--rate must be a positive number, got {}", o.rate);
                }
                Ok(Command::Publish(o))
            }
            other => bail!("unknown command {other:?}\n{USAGE}"),
        }
    }
}

fn number<T: std::str::FromStr>(name: &str, text: &str) -> Result<T>
where
    T::Err: std::error::Error + Send + Sync + 'static,
{
    text.parse()
        .with_context(|| format!("option {name}: {text:?} is not a valid number"))
}
