// Unity receiver for the livedance `core` OSC profile, using OscJack
// (https://github.com/keijiro/OscJack; add it through the Package Manager).
// Attach to a GameObject, assign 24 joint Transforms in SMPL order (or leave them empty
// to spawn spheres), and run `livedance demo --osc <this machine>:9000`.
// livedance is right-handed (x = dancer's left, y up, z forward); Unity is left-handed:
// position (x, y, z) -> (x, y, -z), rotation quaternion (x, y, z, w) -> (-x, -y, z, w).
using OscJack;
using UnityEngine;

public class LivedanceReceiver : MonoBehaviour
{
    public int port = 9000;
    public bool applyLocalRotations = false;  // true: drive a rig's joints by rotation
    public Transform[] joints = new Transform[24];

    static readonly string[] Names = {
        "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2",
        "left_ankle", "right_ankle", "spine3", "left_foot", "right_foot", "neck",
        "left_collar", "right_collar", "head", "left_shoulder", "right_shoulder",
        "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_hand", "right_hand" };

    OscServer _server;
    readonly Vector3[] _pos = new Vector3[24];
    readonly Quaternion[] _rot = new Quaternion[24];
    readonly object _lock = new object();

    void Start()
    {
        for (int i = 0; i < 24; i++)
        {
            if (joints[i] == null)
            {
                var s = GameObject.CreatePrimitive(PrimitiveType.Sphere);
                s.transform.localScale = Vector3.one * 0.06f;
                s.transform.parent = transform;
                joints[i] = s.transform;
            }
            _rot[i] = Quaternion.identity;
        }
        _server = new OscServer(port);
        for (int i = 0; i < 24; i++)
        {
            int j = i;
            _server.MessageDispatcher.AddCallback($"/livedance/p1/{Names[j]}/pos", (a, d) =>
            {
                var p = new Vector3(d.GetElementAsFloat(0), d.GetElementAsFloat(1),
                                    -d.GetElementAsFloat(2));  // right- to left-handed
                lock (_lock) _pos[j] = p;
            });
            _server.MessageDispatcher.AddCallback($"/livedance/p1/{Names[j]}/rot", (a, d) =>
            {
                var q = new Quaternion(-d.GetElementAsFloat(0), -d.GetElementAsFloat(1),
                                       d.GetElementAsFloat(2), d.GetElementAsFloat(3));
                lock (_lock) _rot[j] = q;
            });
        }
    }

    void Update()
    {
        lock (_lock)
        {
            for (int i = 0; i < 24; i++)
            {
                if (applyLocalRotations) joints[i].localRotation = _rot[i];
                else joints[i].localPosition = _pos[i];
            }
        }
    }

    void OnDestroy() => _server?.Dispose();
}
