//! Initial conditions set from outside before the first step: a replay
//! starts the twin at the chamber pressures a log measured, instead of the
//! builder's holding pressures.

use super::twin::Twin;
use crate::error::{Error, Result};

impl Twin {
    /// Set joint `j`'s chamber pressures [Pa gauge] before the first step
    /// (clamped to the vapour floor like the builder's; resets the
    /// hydraulic ledger). An error once the twin has stepped.
    pub fn set_initial_pressures(&mut self, j: usize, p_a_pa: f64, p_b_pa: f64) -> Result<()> {
        self.before_first_step("set_initial_pressures")?;
        if j >= self.joints.len() {
            return Err(Error::Usage(format!(
                "set_initial_pressures: joint {j} of {}",
                self.joints.len()
            )));
        }
        self.circuit.set_pressures(j, p_a_pa, p_b_pa);
        Ok(())
    }

    /// Set the pump's supply pressure [Pa gauge] before the first step (a
    /// constant-pressure source keeps its own).
    pub fn set_initial_supply_pressure(&mut self, p_pa: f64) -> Result<()> {
        self.before_first_step("set_initial_supply_pressure")?;
        self.circuit.set_supply_pressure(p_pa);
        Ok(())
    }

    fn before_first_step(&self, what: &str) -> Result<()> {
        if self.step_index > 0 || self.pending_tick {
            return Err(Error::Usage(format!(
                "{what}: an initial condition, only before the first step"
            )));
        }
        Ok(())
    }
}
