//! Event file formats: one module per format, each with a streaming decoder (an
//! [`EventSource`](crate::events::EventSource)) and an encoder (an
//! [`EventSink`](crate::events::EventSink)).
pub mod hdf5;
