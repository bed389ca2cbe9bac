//! `rotorcast decode`.

use super::GlobalOpts;
use crate::error::{Error, Result};
use clap::Args;

#[derive(Args, Debug)]
pub struct DecodeArgs {}

pub fn run(_args: DecodeArgs, _g: &GlobalOpts) -> Result<()> {
    Err(Error::Usage("`decode` is not built yet".into()))
}
