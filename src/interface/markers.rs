//! Serde mirrors of the `visualization_msgs` markers the node draws in RViz, and the
//! `geometry_msgs` and `std_msgs` types they hold.

use super::msg::Header;

ros_struct!(
    /// `builtin_interfaces/Duration`.
    Duration as "builtin_interfaces/Duration" {
        /// Seconds.
        sec: i32,
        /// Nanoseconds, 0 to 999 999 999.
        nanosec: u32,
    }
);

ros_struct!(
    /// `geometry_msgs/Point`, metres.
    Point as "geometry_msgs/Point" {
        /// x.
        x: f64,
        /// y.
        y: f64,
        /// z.
        z: f64,
    }
);

ros_struct!(
    /// `geometry_msgs/Quaternion`.
    Quaternion as "geometry_msgs/Quaternion" {
        /// x.
        x: f64,
        /// y.
        y: f64,
        /// z.
        z: f64,
        /// w (1 with x, y, z 0: no rotation).
        w: f64,
    }
);

ros_struct!(
    /// `geometry_msgs/Pose`.
    Pose as "geometry_msgs/Pose" {
        /// Position.
        position: Point,
        /// Orientation.
        orientation: Quaternion,
    }
);

ros_struct!(
    /// `geometry_msgs/Vector3`.
    Vector3 as "geometry_msgs/Vector3" {
        /// x.
        x: f64,
        /// y.
        y: f64,
        /// z.
        z: f64,
    }
);

ros_struct!(
    /// `std_msgs/ColorRGBA`, each 0 to 1.
    ColorRgba as "std_msgs/ColorRGBA" {
        /// Red.
        r: f32,
        /// Green.
        g: f32,
        /// Blue.
        b: f32,
        /// Opacity.
        a: f32,
    }
);

ros_struct!(
    /// `sensor_msgs/CompressedImage` (a marker's texture; the node sends none).
    CompressedImage as "sensor_msgs/CompressedImage" {
        /// Header.
        header: Header,
        /// Format.
        format: String,
        /// Bytes.
        data: Vec<u8>,
    }
);

ros_struct!(
    /// `visualization_msgs/UVCoordinate`.
    UvCoordinate as "visualization_msgs/UVCoordinate" {
        /// u.
        u: f32,
        /// v.
        v: f32,
    }
);

ros_struct!(
    /// `visualization_msgs/MeshFile` (the node sends none).
    MeshFile as "visualization_msgs/MeshFile" {
        /// File name.
        filename: String,
        /// Bytes.
        data: Vec<u8>,
    }
);

ros_struct!(
    /// `visualization_msgs/Marker`.
    Marker as "visualization_msgs/Marker" {
        /// Frame and time.
        header: Header,
        /// Namespace: with `id`, names the marker.
        ns: String,
        /// Id within the namespace.
        id: i32,
        /// [`Marker::SPHERE`], [`Marker::TEXT_VIEW_FACING`], ...
        r#type: i32,
        /// [`Marker::ADD`] or [`Marker::DELETE`], [`Marker::DELETEALL`].
        action: i32,
        /// Pose in the frame.
        pose: Pose,
        /// Size, metres (text: `z` is the height of a capital letter).
        scale: Vector3,
        /// Colour.
        color: ColorRgba,
        /// How long RViz keeps it (0: until replaced).
        lifetime: Duration,
        /// Whether it moves with its frame.
        frame_locked: bool,
        /// Points of list types.
        points: Vec<Point>,
        /// Per-point colours.
        colors: Vec<ColorRgba>,
        /// Texture resource.
        texture_resource: String,
        /// Texture.
        texture: CompressedImage,
        /// Texture coordinates.
        uv_coordinates: Vec<UvCoordinate>,
        /// Text of text markers.
        text: String,
        /// Mesh resource.
        mesh_resource: String,
        /// Mesh.
        mesh_file: MeshFile,
        /// Whether a mesh uses its own materials.
        mesh_use_embedded_materials: bool,
    }
);

impl Marker {
    /// A sphere.
    pub const SPHERE: i32 = 2;
    /// Spheres at `points`, coloured by `colors`.
    pub const SPHERE_LIST: i32 = 7;
    /// Text that always faces the viewer.
    pub const TEXT_VIEW_FACING: i32 = 9;
    /// Adds or replaces the marker.
    pub const ADD: i32 = 0;
    /// Deletes the marker.
    pub const DELETE: i32 = 2;
    /// Deletes every marker of the namespace.
    pub const DELETEALL: i32 = 3;
}

ros_struct!(
    /// `visualization_msgs/MarkerArray`.
    MarkerArray as "visualization_msgs/MarkerArray" {
        /// The markers.
        markers: Vec<Marker>,
    }
);
