//! Label classes and the per-pixel class map (docs/design.md#4-data: 0 unknown, 1 free, 2 obstacle,
//! 3 intention).

use image::{GrayImage, Luma};
use thiserror::Error;

/// A label class; the discriminant is the id stored in label PNGs.
#[repr(u8)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Class {
    /// Nothing the laser vouches for: sky, far ground, ground behind obstacles.
    Unknown = 0,
    /// Ground the laser sees empty.
    Free = 1,
    /// Laser returns above the ground and the image below them down to the ground.
    Obstacle = 2,
    /// The ground the vehicle drives over next (the driving intention).
    Intention = 3,
}

impl Class {
    /// Every class in id order.
    pub const ALL: [Class; 4] = [Class::Unknown, Class::Free, Class::Obstacle, Class::Intention];

    /// The id stored in label PNGs.
    pub fn id(self) -> u8 {
        self as u8
    }

    /// The lower-case name used in messages and the UI.
    pub fn name(self) -> &'static str {
        match self {
            Class::Unknown => "unknown",
            Class::Free => "free",
            Class::Obstacle => "obstacle",
            Class::Intention => "intention",
        }
    }
}

/// A byte that is no class id.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
#[error("class id {0} is not one of 0 unknown, 1 free, 2 obstacle, 3 intention")]
pub struct UnknownClassId(pub u8);

impl TryFrom<u8> for Class {
    type Error = UnknownClassId;

    fn try_from(id: u8) -> Result<Self, Self::Error> {
        Class::ALL.get(usize::from(id)).copied().ok_or(UnknownClassId(id))
    }
}

/// A pixel of a grey image that holds no class id.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
#[error("pixel ({u}, {v}) holds {source}")]
pub struct ClassIdAt {
    /// Column.
    pub u: u32,
    /// Row.
    pub v: u32,
    /// The offending value.
    pub source: UnknownClassId,
}

/// One class per pixel, stored as an 8-bit grey image of class ids.
#[derive(Debug, Clone, PartialEq)]
pub struct LabelMap {
    ids: GrayImage,
}

impl LabelMap {
    /// A `width` × `height` map of one class.
    pub fn filled(width: u32, height: u32, class: Class) -> Self {
        Self { ids: GrayImage::from_pixel(width, height, Luma([class.id()])) }
    }

    /// Takes a grey image of class ids; errors at the first pixel holding no class id.
    pub fn from_ids(ids: GrayImage) -> Result<Self, ClassIdAt> {
        if let Some((u, v, p)) = ids.enumerate_pixels().find(|(_, _, p)| Class::try_from(p.0[0]).is_err()) {
            return Err(ClassIdAt { u, v, source: UnknownClassId(p.0[0]) });
        }
        Ok(Self { ids })
    }

    /// Width, pixels.
    pub fn width(&self) -> u32 {
        self.ids.width()
    }

    /// Height, pixels.
    pub fn height(&self) -> u32 {
        self.ids.height()
    }

    /// The class at pixel (u, v), or `None` outside the map.
    pub fn class_at(&self, u: u32, v: u32) -> Option<Class> {
        self.ids.get_pixel_checked(u, v).and_then(|p| Class::try_from(p.0[0]).ok())
    }

    /// Sets pixel (u, v); pixels outside the map are ignored.
    pub fn set(&mut self, u: u32, v: u32, class: Class) {
        if let Some(p) = self.ids.get_pixel_mut_checked(u, v) {
            *p = Luma([class.id()]);
        }
    }

    /// How many pixels have `class`.
    pub fn count(&self, class: Class) -> usize {
        self.ids.as_raw().iter().filter(|&&id| id == class.id()).count()
    }

    /// A 0/255 mask of the pixels of `class`.
    pub fn mask(&self, class: Class) -> GrayImage {
        GrayImage::from_fn(self.width(), self.height(), |u, v| {
            Luma([if self.ids.get_pixel(u, v).0[0] == class.id() { 255 } else { 0 }])
        })
    }

    /// The class ids as a grey image (what label PNGs store).
    pub fn ids(&self) -> &GrayImage {
        &self.ids
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn class_ids_round_trip_and_others_are_refused() {
        for class in Class::ALL {
            assert_eq!(Class::try_from(class.id()), Ok(class));
        }
        assert_eq!(Class::try_from(4), Err(UnknownClassId(4)));
    }

    #[test]
    fn a_map_counts_masks_and_refuses_foreign_ids() {
        let mut map = LabelMap::filled(4, 3, Class::Free);
        map.set(1, 2, Class::Intention);
        map.set(9, 9, Class::Obstacle);
        assert_eq!((map.count(Class::Free), map.count(Class::Intention), map.count(Class::Obstacle)), (11, 1, 0));
        assert_eq!(map.class_at(1, 2), Some(Class::Intention));
        assert_eq!(map.class_at(4, 0), None);
        let mask = map.mask(Class::Intention);
        assert_eq!((mask.get_pixel(1, 2).0[0], mask.get_pixel(0, 0).0[0]), (255, 0));

        let mut ids = map.ids().clone();
        ids.put_pixel(3, 1, Luma([7]));
        let err = LabelMap::from_ids(ids).unwrap_err();
        assert_eq!(err, ClassIdAt { u: 3, v: 1, source: UnknownClassId(7) });
        assert!(err.to_string().contains("pixel (3, 1) holds class id 7"), "{err}");
    }
}
