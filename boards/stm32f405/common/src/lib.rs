//! What the STM32F405 firmware (`boards/stm32f405/firmware`) and its host
//! checker (`boards/stm32f405/host`) share, so both sides read the same
//! inputs and speak the same wire format:
//!
//! - [`cases`]: the golden-cases file written by
//!   `exporter/examples/golden_cases.rs` (layout: `exporter/src/golden.rs`),
//!   read with bounds checks and no allocation;
//! - [`run`]: one case through the whole-clip API ([`run::whole_clip`]) and
//!   through the step API ([`run::play`], `interaug_runtime::Playback`,
//!   one frame per [`run::Pace::tick`]);
//! - [`wire`]: the messages the firmware sends over its USART, as
//!   COBS-framed postcard.
//!
//! Nothing here can panic on bad input: a short or malformed cases file is a
//! [`cases::CasesError`], a task the model refuses a
//! [`interaug_runtime::TaskError`].
#![cfg_attr(not(test), no_std)]
#![deny(missing_docs)]

pub mod cases;
pub mod run;
pub mod wire;
