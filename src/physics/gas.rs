//! Constants of air and the standard-litre unit in which air use is reported (ISO 6358).

/// Gas constant of dry air R_air [J/(kg K)].
pub const AIR_GAS_CONSTANT: f64 = 287.05;
/// Reference density of air at standard conditions rho0 [kg/m^3] (ISO 6358); one standard
/// litre of air has mass rho0 / 1000 kg.
pub const REFERENCE_DENSITY: f64 = 1.185;
/// Reference temperature T0 [K] (ISO 6358).
pub const REFERENCE_TEMPERATURE: f64 = 293.15;

/// Kilograms of air to standard litres.
pub fn standard_litres(mass: f64) -> f64 {
    mass / REFERENCE_DENSITY * 1000.0
}
