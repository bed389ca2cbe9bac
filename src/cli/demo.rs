//! `rotorcast demo`.

use super::GlobalOpts;
use crate::error::{Error, Result};
use clap::Args;

#[derive(Args, Debug)]
pub struct DemoArgs {}

pub fn run(_args: DemoArgs, _g: &GlobalOpts) -> Result<()> {
    Err(Error::Usage("`demo` is not built yet".into()))
}
