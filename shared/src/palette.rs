//! Semantic classes and their colours (the CARLA palette of DESIGN §3).

/// A semantic class of the segmentation camera.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
#[repr(u8)]
pub enum Class {
    /// Drivable asphalt.
    Road = 0,
    /// Painted lane line (drivable).
    RoadLine = 1,
    /// Shoulder or sidewalk (not drivable).
    Shoulder = 2,
    /// Grass and ground beside the track (not drivable).
    Terrain = 3,
    /// Sky above the horizon.
    Sky = 4,
    /// A car (other agents and traffic).
    Car = 5,
    /// A bicycle.
    Bicycle = 6,
    /// A traffic cone.
    Cone = 7,
    /// A barricade.
    Barricade = 8,
}

/// Number of classes.
pub const CLASS_COUNT: usize = 9;

impl Class {
    /// Every class, in index order.
    pub const ALL: [Class; CLASS_COUNT] = [
        Class::Road,
        Class::RoadLine,
        Class::Shoulder,
        Class::Terrain,
        Class::Sky,
        Class::Car,
        Class::Bicycle,
        Class::Cone,
        Class::Barricade,
    ];

    /// The class's colour, RGB.
    pub const fn color(self) -> [u8; 3] {
        match self {
            Class::Road => [128, 64, 128],
            Class::RoadLine => [157, 234, 50],
            Class::Shoulder => [244, 35, 232],
            Class::Terrain => [152, 251, 152],
            Class::Sky => [70, 130, 180],
            Class::Car => [0, 0, 142],
            Class::Bicycle => [119, 11, 32],
            Class::Cone => [255, 165, 0],
            Class::Barricade => [200, 128, 128],
        }
    }

    /// The class at `index`, if any.
    pub const fn from_index(index: u8) -> Option<Class> {
        if (index as usize) < CLASS_COUNT { Some(Self::ALL[index as usize]) } else { None }
    }

    /// The class whose colour is exactly `rgb`; `None` for any other colour.
    ///
    /// The palette's red values are all distinct, so one table lookup on red finds the only
    /// candidate (this runs for every input pixel of every step).
    pub fn from_color(rgb: [u8; 3]) -> Option<Class> {
        let candidate = Self::from_index(BY_RED[rgb[0] as usize])?;
        (candidate.color() == rgb).then_some(candidate)
    }

    /// Whether a vehicle may drive on this class.
    pub const fn is_drivable(self) -> bool {
        matches!(self, Class::Road | Class::RoadLine)
    }

    /// Whether this class is something to not hit.
    pub const fn is_obstacle(self) -> bool {
        matches!(self, Class::Car | Class::Bicycle | Class::Cone | Class::Barricade)
    }
}

/// Class index by red value (`u8::MAX` where no palette colour has that red).
const BY_RED: [u8; 256] = {
    let mut t = [u8::MAX; 256];
    let mut i = 0;
    while i < CLASS_COUNT {
        let red = Class::ALL[i].color()[0] as usize;
        assert!(t[red] == u8::MAX, "palette red values must be distinct");
        t[red] = i as u8;
        i += 1;
    }
    t
};
