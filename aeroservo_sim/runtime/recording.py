"""The recorder node's parameters, checked once: :class:`RecorderConfig`.

``recorder_node`` declares the :data:`~aeroservo_sim.runtime.parameters.RECORDER` table and
builds its configuration with :meth:`RecorderConfig.from_parameters`, which checks the values
(bag folder, storage, the run's parameters as JSON, mode and lockstep reliability) and resolves
the defaults that come from the run's parameters. Plain Python: no rclpy.
"""
import json
import os
from dataclasses import dataclass, field

from ..inputs.errors import InputError
from ..vocabulary import MODES, RELIABILITIES, STORAGES

__all__ = ['RecorderConfig']


@dataclass(frozen=True)
class RecorderConfig:
    """The recorder node's parameters, validated once (:meth:`from_parameters`).

    Attributes
    ----------
    output : str
        The bag folder to create: absolute, ``~`` expanded; it does not exist yet.
    storage : {'mcap', 'sqlite3'}
        The bag's storage.
    mode : {'realtime', 'lockstep', 'freerun'}
        The plant's mode (QoS and time source): the ``mode`` parameter, else
        ``run_parameters['mode']``, else ``'lockstep'``.
    lockstep_reliability : {'reliable', 'best_effort'}
        The plant's lockstep reliability: the parameter, else
        ``run_parameters['lockstep_reliability']``, else ``'reliable'``.
    run_parameters : dict
        The run's parameters (the ``run_parameters`` JSON object), stored in the bag.
    run_id : str
        The run the recorder belongs to (empty: the first plant's).
    history_depth : int
        Reader history depth of every subscription.
    topics : dict of str to str
        The topic parameters (``sensors_topic``, ..., ``recorder_status_topic``) and their
        names as given (not yet resolved).
    """

    output: str
    storage: str
    mode: str
    lockstep_reliability: str
    run_parameters: dict
    run_id: str
    history_depth: int
    topics: dict = field(default_factory=dict)

    @property
    def sim_time(self):
        """True where the bag is stamped with sim time (``/clock``): every mode but realtime."""
        return self.mode != 'realtime'

    @classmethod
    def from_parameters(cls, values, node='recorder_node'):
        """Check the declared values (``{name: value}``) and resolve the defaults.

        Parameters
        ----------
        values : dict
            The values of the recorder's parameters (``declare_all(node, RECORDER)``).
        node : str, optional
            The node's name, used in the errors.

        Returns
        -------
        RecorderConfig

        Raises
        ------
        InputError
            Naming the parameter (or, for an existing bag folder, the folder): no ``output``
            given, an ``output`` that exists already, a ``storage`` not in ``STORAGES``, a
            ``run_parameters`` that is not a JSON object, a ``mode`` or
            ``lockstep_reliability`` (given or from the run's parameters) not among the
            allowed words.
        """
        if not values['output']:
            raise InputError('no bag folder given (parameter output)', node, 'output')
        output = os.path.abspath(os.path.expanduser(values['output']))
        if os.path.exists(output):
            raise InputError('the bag folder exists already; not overwriting it', output)
        if values['storage'] not in STORAGES:
            raise InputError(f'must be one of {STORAGES}, got {values["storage"]!r}', node,
                             'storage')
        try:
            run_parameters = json.loads(values['run_parameters'] or '{}')
        except ValueError as exc:
            raise InputError(f'not JSON: {exc}', node, 'run_parameters') from None
        if not isinstance(run_parameters, dict):
            raise InputError('must be a JSON object', node, 'run_parameters')
        mode = values['mode'] or run_parameters.get('mode') or 'lockstep'
        if mode not in MODES:
            raise InputError(f'must be one of {MODES}, got {mode!r}', node, 'mode')
        reliability = (values['lockstep_reliability']
                       or run_parameters.get('lockstep_reliability') or 'reliable')
        if reliability not in RELIABILITIES:
            raise InputError(f'must be one of {RELIABILITIES}, got {reliability!r}', node,
                             'lockstep_reliability')
        return cls(output=output, storage=values['storage'], mode=mode,
                   lockstep_reliability=reliability, run_parameters=run_parameters,
                   run_id=values['run_id'], history_depth=values['history_depth'],
                   topics={k: v for k, v in values.items() if k.endswith('_topic')})
