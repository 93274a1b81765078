//! no_std codec for the haptic joystick serial link (see `PROTOCOL.md`).
#![no_std]
