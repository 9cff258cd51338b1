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

impl CriticNet {
    /// The critic of the general code ([`Network::prepare_general`]).
    #[doc(hidden)]
    pub fn general(net: &Network) -> CriticNet {
        CriticNet(net.prepare_general())
    }
}

impl ActionNet {
    /// The action network of the general code ([`Network::prepare_general`]).
    #[doc(hidden)]
    pub fn general(net: &Network) -> ActionNet {
        ActionNet(net.prepare_general())
    }
}

impl Costate for CriticNet {
    fn costate(&self, x: &PlantState) -> Vector4<f64> {
        let n = self.0.network().inputs();
        let mut l = Vector4::zeros();
        self.0
            .forward_into(&input(self.0.network(), x)[..n], &mut l.as_mut_slice()[..n]);
        l
    }

    fn costate_with_jacobian(&self, x: &PlantState) -> (Vector4<f64>, Matrix4<f64>) {
        let n = self.0.network().inputs();
        let mut l = Vector4::zeros();
        let mut jac = [0.0; 16];
        self.0.forward_with_input_jacobian_into(
            &input(self.0.network(), x)[..n],
            &mut l.as_mut_slice()[..n],
            &mut jac[..n * n],
        );
        let mut j = Matrix4::zeros();
        for r in 0..n {
            for c in 0..n {
                j[(r, c)] = jac[r * n + c];
            }
        }
        (l, j)
    }
}

impl ActionNet {
    /// The commands before the clip of `4 G` states at once, in AVX2 lanes, where this
    /// CPU takes them; each the bits of [`ActionLaw::preclip`].
    pub(crate) fn preclip_lanes<const G: usize>(
        &self,
        states: &[PlantState],
    ) -> Option<[[f64; 4]; G]> {
        let kernel = self.0.kernel.as_ref()?;
        let rows: [[[f64; 4]; 4]; G] = std::array::from_fn(|g| {
            std::array::from_fn(|i| {
                let s = states[4 * g + i].as_slice();
                [s[0], s[1], s[2], s[3]]
            })
        });
        kernel.action_lanes(&rows)
    }

    /// [`ActionLaw::preclip`] with each layer's units in lanes where this CPU takes
    /// them (the same bits): for a command that no other waits for.
    pub(crate) fn preclip_across_units(&self, x: &PlantState) -> Option<f64> {
        let s = x.as_slice();
        self.0
            .kernel
            .as_ref()?
            .action_across_units(&[s[0], s[1], s[2], s[3]])
    }

    /// [`ActionNet::preclip_lanes`] for `8 G` states in AVX-512 lanes.
    pub(crate) fn preclip_lanes_x8<const G: usize>(
        &self,
        states: &[PlantState],
    ) -> Option<[[f64; 8]; G]> {
        let kernel = self.0.kernel.as_ref()?;
        let rows: [[[f64; 4]; 8]; G] = std::array::from_fn(|g| {
            std::array::from_fn(|i| {
                let s = states[8 * g + i].as_slice();
                [s[0], s[1], s[2], s[3]]
            })
        });
        kernel.action_lanes_x8(&rows)
    }
}

impl ActionLaw for ActionNet {
    fn preclip(&self, x: &PlantState) -> f64 {
        let n = self.0.network().inputs();
        let mut y = [0.0];
        self.0
            .forward_into(&input(self.0.network(), x)[..n], &mut y);
        y[0]
    }

    fn preclip_with_gradient(&self, x: &PlantState) -> (f64, Vector4<f64>) {
        let n = self.0.network().inputs();
        let mut y = [0.0];
        let mut g = Vector4::zeros();
        self.0.forward_with_input_jacobian_into(
            &input(self.0.network(), x)[..n],
            &mut y,
            &mut g.as_mut_slice()[..n],
        );
        (y[0], g)
    }
}
