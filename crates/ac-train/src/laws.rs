//! The networks as the DHP targets see them: the critic as a costate `lambda(x)`, the
//! action network as the command before the elevator's clip. Both read the first
//! `inputs()` components of the plant state (3, or 4 with the actuator lag).

use nalgebra::{Matrix4, Vector4};

use f8_plant::PlantState;

use crate::dhp::{ActionLaw, Costate};
use crate::net::{Network, Prepared};

#[derive(Debug, Clone, PartialEq)]
pub struct CriticNet(Prepared);

#[derive(Debug, Clone, PartialEq)]
pub struct ActionNet(Prepared);

impl CriticNet {
    pub fn new(net: &Network) -> CriticNet {
        CriticNet(net.prepare())
    }
}

impl ActionNet {
    pub fn new(net: &Network) -> ActionNet {
        ActionNet(net.prepare())
    }
}

fn input(net: &Network, x: &PlantState) -> [f64; 4] {
    let mut v = [0.0; 4];
    v[..net.inputs()].copy_from_slice(&x.as_slice()[..net.inputs()]);
    v
}

impl Costate for CriticNet {
    fn costate(&self, x: &PlantState) -> Vector4<f64> {
        let n = self.0.network().inputs();
        let y = self.0.forward(&input(self.0.network(), x)[..n]);
        let mut l = Vector4::zeros();
        l.as_mut_slice()[..n].copy_from_slice(&y);
        l
    }

    fn costate_with_jacobian(&self, x: &PlantState) -> (Vector4<f64>, Matrix4<f64>) {
        let n = self.0.network().inputs();
        let (y, jac) = self
            .0
            .forward_with_input_jacobian(&input(self.0.network(), x)[..n]);
        let mut l = Vector4::zeros();
        l.as_mut_slice()[..n].copy_from_slice(&y);
        let mut j = Matrix4::zeros();
        for r in 0..n {
            for c in 0..n {
                j[(r, c)] = jac[r * n + c];
            }
        }
        (l, j)
    }
}

impl ActionLaw for ActionNet {
    fn preclip(&self, x: &PlantState) -> f64 {
        let n = self.0.network().inputs();
        self.0.forward(&input(self.0.network(), x)[..n])[0]
    }

    fn preclip_with_gradient(&self, x: &PlantState) -> (f64, Vector4<f64>) {
        let n = self.0.network().inputs();
        let (y, jac) = self
            .0
            .forward_with_input_jacobian(&input(self.0.network(), x)[..n]);
        let mut g = Vector4::zeros();
        g.as_mut_slice()[..n].copy_from_slice(&jac[..n]);
        (y[0], g)
    }
}
