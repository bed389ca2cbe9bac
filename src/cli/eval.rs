//! `rotorcast eval`.

use super::GlobalOpts;
use crate::error::{Error, Result};
use clap::Args;

#[derive(Args, Debug)]
pub struct EvalArgs {}

pub fn run(_args: EvalArgs, _g: &GlobalOpts) -> Result<()> {
    Err(Error::Usage("`eval` is not built yet".into()))
}
