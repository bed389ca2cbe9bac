//! `rotorcast synth`.

use super::GlobalOpts;
use crate::error::{Error, Result};
use clap::Args;

#[derive(Args, Debug)]
pub struct SynthArgs {}

pub fn run(_args: SynthArgs, _g: &GlobalOpts) -> Result<()> {
    Err(Error::Usage("`synth` is not built yet".into()))
}
